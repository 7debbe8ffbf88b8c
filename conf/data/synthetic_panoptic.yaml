# Synthetic scenes in the real Panoptic calibration (session 160906_band1, the 5 standard HD
# cameras, world remapped to z up): 1-5 people from the shipped pose bank, evidence from the
# detection noise model.
# Train here, evaluate with data=panoptic (the 20 ground-truth frames, same cameras).
_target_: mvgnn.data.datamodules.SyntheticDataModule
_convert_: all
rig: panoptic/160906_band1/calibration_160906_band1.json  # under the data root
root: null                 # data root for relative paths (null: $MVGNN_DATA or ../shared/data)
cameras: ["00_03", "00_06", "00_12", "00_13", "00_23"]  # HD cameras, in view order
image_size: null           # VoxelPose calibration files only: [w, h]
z_up: true                 # Panoptic stores a y-down world
space_center: null         # capture box (mm); null with space_size: derived from the cameras
space_size: null
space:                     # capture_space_from_cameras settings (when the box is derived)
  min_views: 2
  floor_z: 0.0
  height: 2000.0
  grid_step: 200.0
  min_angle_deg: 30.0
  max_distance: 20000.0
  margin_px: 0.0
pose_bank: null            # a pose-bank .npz; null: the shipped one
sampler:                   # SceneSampler settings
  min_people: 1
  max_people: 5
  rotation_range_deg: [-180.0, 180.0]
  floor_z: 0.0
  min_distance: 500.0      # mm between roots (or footprint discs)
  separation: root         # root | footprint
  near_probability: 0.3    # a person placed close to an earlier one (VoxelPose recipe)
  near_distance: 1000.0
  min_views: 2
  min_visible_fraction: 0.75
  margin_px: 0.0
  tries_per_person: 64
  batch_size: 16
  scene_tries: 20
noise: null                # null: shipped default; "generic"; a YAML file; or {field: value}
train_size: 10000
val_size: 500
test_size: 300             # the protocol of experiments/results/table3_*.md, table4_prg.md
train_seed: 0
val_seed: 1
test_seed: 2
batch_size: 8
num_workers: 0
persistent_workers: false
