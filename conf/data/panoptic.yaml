# The CMU Panoptic ground-truth frames shipped with the data (session 160906_band1, 20 HD
# frames, 3 people) seen by the real calibration's HD cameras (z up, mm); the 2D evidence is
# drawn from the detection noise model, seeded (no real Panoptic detections ship).
# Val / test / predict only: train with data=synthetic_panoptic.
_target_: mvgnn.data.datamodules.PanopticDataModule
_convert_: all
root: null
calibration: panoptic/160906_band1/calibration_160906_band1.json
poses: panoptic/160906_band1/hdPose3d_stage1_coco19
cameras: ["00_03", "00_06", "00_12", "00_13", "00_23"]
noise: null                # null: shipped default; "generic"; a YAML file; or {field: value}
seed: 0
gt_joints: canonical15     # canonical15 | panoptic15 (VoxelPose's Panoptic protocol)
min_confidence: 0.1        # Panoptic joints below it are missing (NaN)
space_center: null
space_size: null
space:
  min_views: 2
  floor_z: 0.0
  height: 2000.0
  grid_step: 200.0
  min_angle_deg: 30.0
  max_distance: 20000.0
  margin_px: 0.0
batch_size: 1
num_workers: 0
persistent_workers: false
