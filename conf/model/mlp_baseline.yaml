# The MLP-Baseline of the CRG ablation (paper table 4): CRG's system (inputs, training queries,
# target, loss, search) with another net: CRG's per-view inputs concatenated over a fixed view
# order into an MLP of about CRG's parameter count. (Not `defaults: [crg]`: Hydra would merge
# CRG's net settings into this net.)
defaults:
  - /search/settings@search    # the typed search settings (mvgnn.models.search.SearchSettings)
  - _self_

_target_: mvgnn.models.crg.CRGModule
_convert_: all                 # plain dicts and lists for save_hyperparameters
_recursive_: false             # net: and optimizer: reach the module as configs (it builds them)
net:
  _target_: mvgnn.models.mlp_baseline.MLPBaselineNet
  num_views: 5                 # the rig's view count (fixed: the MLP cannot take another)
  hidden_channels: null        # null: match the parameter count of CRG built from `crg`
  num_layers: 2
  crg: null                    # CRGNet widths to match (null: its defaults, as in crg.yaml)
descriptor_radii_px: [24.0, 48.0]
descriptor_directions: 8
queries_per_frame: 256
positive_fraction: 0.8
positive_sigma: 400.0
target_sigma: 200.0
val_proposal_noise: 150.0
search: {}                     # the search settings, as CRG's (mvgnn.models.search.SearchSettings)
lr_schedule: constant          # constant | cosine: decays to 0 over the run's steps
optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 1.0e-4
