# The real Shelf test frames (Belagiannis et al., CVPR 2014; the 301 frames 300-600 as
# distributed by 4D-Association): its OpenPose BODY_25 detections mapped to canonical15 and the
# gt.txt ground truth. Test / predict only: train with data=synthetic_shelf.
_target_: mvgnn.data.datamodules.ShelfDataModule
_convert_: all
root: null                 # data root (null: $MVGNN_DATA or ../shared/data)
folder: shelf/4d_association   # calibration.json, detection/{view}.txt, gt.txt (under root)
cameras: null              # views to use, in order; null: all 5
gt_joints: shelf14         # shelf14 (the PCP protocol) | shelf15 (as stored) | canonical15
min_score: 0.0             # drop detections scoring below it
parse: true                # group candidates into 2D people by their PAFs (false: ungrouped)
ungrouped: true            # with parse, keep the candidates no person took (false: only the people's, as OpenPose --write_json without --part_candidates)
space_center: null         # capture box (mm); null: derived as for synthetic_shelf
space_size: null
space:
  min_views: 2
  floor_z: 0.0
  height: 2000.0
  grid_step: 200.0
  min_angle_deg: 30.0
  max_distance: 20000.0
  margin_px: 0.0
frames: null               # frame indices 0..300 to keep; null: all
batch_size: 1
num_workers: 0
persistent_workers: false
