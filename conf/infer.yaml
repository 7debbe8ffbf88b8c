# mvgnn-infer: 3D poses from a calibration file and a file of per-view 2D detections.
#   mvgnn-infer rig=my_rig.yaml detections=detections.json
#   mvgnn-infer rig=calibration.json detections=openpose_json/ pipeline=mmg_crg
#   mvgnn-infer rig=shelf detections=dets.json prg_checkpoint=null pictures=0
# Writes poses.json (mvgnn.data.predictions layout, canonical15 joints, mm, world frame, with
# the joint confidences) and pictures/ (3D scene + per-view reprojections) into the run
# directory. Detection formats: mvgnn.data.readers.detections (the mvgnn JSON, or OpenPose
# --write_json folders, one per camera).
defaults:
  - _self_
  - pipeline_defaults
  - pipeline: epi_tri    # Epi + triangulation + the shipped PRG; auto threshold for the rig
  - paths: default
  - hydra: default

task_name: infer
rig: ???                # calibration file (any format mvgnn.data.readers.read_rig reads) or a shipped rig name
detections: ???         # a detections file or OpenPose folder (views named as the rig's cameras)
min_score: 0.05         # 2D joints scoring below it are dropped (OpenPose writes 0 for a missing one)
space_center: null      # capture box (mm); null with space_size: derived from the cameras
space_size: null
output: poses.json      # under the run directory
pictures: 3             # frames drawn, evenly spaced over the sequence (0: none)
evidence: candidates    # what the view pictures show under the skeletons: candidates | heatmap | null
torch_threads: 1
progress: true
