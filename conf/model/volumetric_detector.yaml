# The volumetric person detector (VoxelPose's cuboid proposal network), image-free:
# the whole capture box cut into bins voxels, the views' evidence heatmaps averaged into each
# voxel over the views that see it, a V2V 3D CNN to a root-likelihood volume, 3D max-pool NMS,
# top-k, threshold, log-parabola sub-voxel refinement. The baseline CRG's search is timed against.
# VoxelPose uses widths [32, 64, 128], a 7^3 front kernel and batch norm, and trains on the full
# grid; these defaults fit a CPU (train_crop, norm: see the module docstring).
_target_: mvgnn.models.volumetric_detector.VolumetricPersonDetector
_convert_: all                 # plain lists in the checkpoint's hyperparameters
_recursive_: false             # net: and optimizer: reach the module as configs (it builds them)
bins: [80, 80, 20]             # voxel centres per axis over the box (Shelf: ~109 x 86 x 105 mm apart)
voxel_mm: null                 # set (mm): fixed voxel size, bins = ceil(space / voxel_mm) (overrides bins)
input_channels: all            # all: 15 joint channels + the centre channel | centre: that one alone
net:
  _target_: mvgnn.nn.v2v.V2VNet
  widths: [16, 32]             # V2V channels per resolution: bins must divide by 2^(len - 1)
  front_kernel: 3              # first convolution's kernel (VoxelPose: 7)
  norm: none                   # none | batch (VoxelPose; learns far slower here) | group (no crops)
sigma_mm: 200.0                # target exp(-d^2 / (2 sigma^2)), d to the nearest ground-truth root
max_people: 10                 # detections per frame at most (top-k after NMS)
threshold: 0.3                 # detections below this output are dropped
nms_voxels: 1                  # NMS half-width in voxels (1: VoxelPose's 3^3 max-pool)
train_crop: [32, 32, 20]       # train on random crops of the grid (voxels, same spacing; null: the
                               # full grid): ~9x cheaper steps; validation and detection: full grid
crop_near_root: 0.8            # share of crops around a ground-truth root (the rest anywhere)
lr_schedule: constant          # constant | cosine: decays to 0 over the run's steps
optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 1.0e-3
