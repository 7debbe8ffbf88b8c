# Synthetic scenes in any rig given by a calibration file: set rig= to the file (absolute, or
# under the data root), in any format mvgnn.data.readers.read_rig reads (the plain mvgnn YAML
# schema, VoxelPose, 4D-Association, Panoptic). Example:
#   data=synthetic data.rig=/path/to/my_rig.yaml data.sampler.max_people=4
# VoxelPose files need data.image_size=[w,h]; Panoptic ones data.cameras=[...] and data.z_up=true.
_target_: mvgnn.data.datamodules.SyntheticDataModule
_convert_: all
rig: ???                   # required: a calibration file or a shipped rig name
root: null                 # data root for relative paths (null: $MVGNN_DATA or ../shared/data)
cameras: null              # views to use, in order (names or indices); null: all
image_size: null           # VoxelPose calibration files only: [w, h]
z_up: false                # Panoptic calibration files only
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
noise: null                # null: shipped default; generic | zero | clean; a YAML file; or
                           # {field: value, level: x} (level: scale every error by x)
noise_levels: null         # [low, high]: train / val scenes at a level drawn per scene (test: noise)
train_size: 10000
val_size: 500
test_size: 500
train_seed: 0
val_seed: 1
test_seed: 2
batch_size: 8
num_workers: 0
persistent_workers: false
