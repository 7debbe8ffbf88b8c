# PRG, the pose regression graph (paper 3.4): refines each person's initial 3D pose over a
# joints-by-views graph (2 EdgeConv-E layers, max-pool over views, 3 over the skeleton) and
# predicts a per-joint confidence. Trains on synthetic scenes from the initial estimator's
# poses at jittered ground-truth centres, e.g.
#   mvgnn-train model=prg data=synthetic_shelf
#   mvgnn-train model=prg model.initial_estimator.name=heatmap_fusion
#   mvgnn-train model=prg model.initial_estimator.name=volumetric +model.initial_estimator.checkpoint=V.ckpt
_target_: mvgnn.models.prg.PRGModule
_convert_: all                 # plain dicts and lists for save_hyperparameters
_recursive_: false             # net: and optimizer: reach the module as configs (it builds them)
net:
  _target_: mvgnn.models.prg.PRGNet
  hidden_channels: 64          # EdgeConv-E width
  visual_embed: 64             # FC widths of the node inputs
  joint_embed: 16
  coord_embed: 16
  prior_embed: 8               # beyond the paper: the estimator's confidence + "missing" flag (0: off)
  camera_embed: 16             # beyond the paper: the view's image axes and mm per px (0: off)
  cross_layers: 2              # EdgeConv-E over joints x views (the paper: 2)
  skeleton_layers: 3           # EdgeConv-E over the pooled skeleton (the paper: 3)
  head_hidden: 64              # the two-layer offset and confidence MLPs
  initial_confidence: false    # beyond the paper: also rate the initial joint; keep it where it is rated better
descriptor_radii_px: [8.0, 16.0, 32.0]
descriptor_directions: 8
initial_estimator:
  name: triangulation          # triangulation | heatmap_fusion | volumetric (+ checkpoint) | ground_truth
centre_jitter: 50.0            # mm per axis on the ground-truth roots (a proposal's error)
pose_jitter: 0.0               # mm per axis on the initial joints (the official code's jitter)
false_proposals: 1             # per frame, centres >= 1 m from everyone (confidence target 0)
offset_scale: 100.0            # mm per unit of the offset head (L1 in these units)
confidence_sigma: 50.0         # mm: joint confidence target exp(-d^2 / (2 sigma^2))
confidence_weight: 0.1
person_threshold: null         # drop people whose mean joint confidence is below this
ray_fill: false                # beyond the paper: a joint one view sees starts on its ray
lr_schedule: constant          # constant | cosine: decays to 0 over the run's steps
optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 5.0e-5                   # the paper
