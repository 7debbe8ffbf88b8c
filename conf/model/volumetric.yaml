# The volumetric initial-pose regressor (VoxelPose's PRN), trained image-free: a
# cube of cube_size mm around each person centre, the views' 15 joint heatmaps averaged into
# bins^3 voxels (views that do not see a voxel left out), a V2V 3D CNN, a soft-argmax per joint.
# VoxelPose uses 64 bins, a 7^3 front kernel and widths [32, 64, 128]; these defaults fit a CPU.
_target_: mvgnn.models.volumetric.VolumetricPoseModule
_convert_: all                 # plain lists in the checkpoint's hyperparameters
_recursive_: false             # net: and optimizer: reach the module as configs (it builds them)
bins: 16                       # voxel centres per axis (133 mm apart over 2000 mm); 32 is 8x the cost
cube_size: [2000.0, 2000.0, 2000.0]   # mm, centred at the person centre (VoxelPose's PRN)
net:
  _target_: mvgnn.nn.v2v.V2VNet
  widths: [16, 32, 64]         # V2V channels per resolution: bins must divide by 2^(len - 1)
  front_kernel: 3              # first convolution's kernel (VoxelPose: 7, ~2x the CPU time)
  norm: batch                  # batch (VoxelPose) | group | none
softmax_beta: 1.0              # soft-argmax inverse temperature (VoxelPose: 100)
centre_jitter: 75.0            # mm per axis: training cubes centred at the root + N(0, this^2)
visibility_channel: false      # true: a 16th input channel, the fraction of views seeing a voxel
lr_schedule: constant          # constant | cosine: decays to 0 over the run's steps
optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 1.0e-3                   # image-free training; the paper's whole model uses 1e-4
