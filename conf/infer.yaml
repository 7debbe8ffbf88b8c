# mvgnn-infer: 3D poses from a calibration file and the 2D detections of each camera.
#   mvgnn-infer rig=my_rig.yaml detections=detections.json
#   mvgnn-infer rig=calibration.json detections=openpose_json/ output_skeleton=body25
#   mvgnn-infer rig=voxelpose_calibration.json rig_image_size=[1920,1080] detections=mmpose/
# Writes poses.json (mvgnn.io.poses, version 2: source frame numbers, per person an id, a score,
# joints in output_skeleton with null where not found, their confidences, and the chain that
# made them) and pictures/ (3D scene + per-view reprojections) into the run directory.
# Detections: the mvgnn JSON, OpenPose-format JSON folders (BODY_25, COCO-18, Halpe-26,
# COCO-WholeBody; one folder per camera) or MMPose predictions (mvgnn.data.readers.open_detections).
defaults:
  - _self_
  - pipeline_defaults
  - pipeline: default    # the best shipped chain (conf/pipeline/default.yaml); auto threshold for the rig
  - paths: default       # where a run writes (conf/paths/)
  - hydra: default

task_name: infer        # names the run directory: outputs/<task_name>/<date>/<time>
rig: ???                # calibration file (any format mvgnn.data.readers.read_rig reads) or a shipped rig name (shelf, campus)
rig_image_size: null    # [width, height] px of every camera, for calibrations that lack it (VoxelPose)
detections: ???         # a detections file, or a folder of OpenPose / MMPose output (views named as the rig's cameras)
skeleton: null          # the detections' joint set (coco17, coco18, body25, halpe26, coco_wholebody133, canonical15; null: from the joint count)
min_score: 0.05         # 2D joints scoring below it are dropped (OpenPose writes 0 for a missing one)
space_center: null      # capture box (mm); null with space_size: derived from the cameras
space_size: null        # its size (mm, 3 numbers; null with space_center: derived from the cameras)
output: poses.json      # under the run directory
overwrite: false        # true: replace an earlier run's outputs in the same run directory (hydra.run.dir); false: refuse
output_skeleton: canonical15  # joints of the written poses: canonical15, shelf14, coco17, body25, panoptic15, h36m17
fps: null               # frames per second, written into poses.json (null: the detections' own, if they say)
pictures: 3             # frames drawn, evenly spaced over the sequence (0: none)
evidence: candidates    # what the view pictures show under the skeletons: candidates | heatmap | null
torch_threads: 1        # intra-op threads (null: torch's default)
progress: true          # progress over the frames: a bar on a terminal, else a log line every 10 %
