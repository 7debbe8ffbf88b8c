# MMG, the multi-view matching graph (paper 3.2). matcher=epipolar gives the paper's "Epi"
# baseline and matcher=ground_truth the "GT" oracle, through the same clustering.
_target_: mvgnn.models.mmg.MMGModule
_convert_: all                 # plain lists in the checkpoint's hyperparameters
_recursive_: false             # net: and optimizer: reach the module as configs (it builds them)
net:                           # the learned matcher's network (matcher epipolar / ground_truth: none)
  _target_: mvgnn.models.mmg.MMGNet
  hidden_channels: 64
  num_layers: 2                # EdgeConv-E layers
  edge_in_classifier: true     # also feed s_corr to the edge classifier
descriptor_radii_px: [24.0, 48.0]
descriptor_directions: 8
m: 10.0                        # s_corr = exp(-m d), d in normalised image units
symmetric_distance: true       # false: the official code's one-way distance per direction
centre_source: gt_jitter       # gt_jitter (the paper) | evidence
centre_noise_px: 25.0
balanced_bce: false            # true: the official code's class-balanced BCE
matcher: learned               # learned | epipolar | ground_truth
threshold: 0.5
lr_schedule: constant          # constant | cosine: decays to 0 over the run's steps
optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 1.0e-4
