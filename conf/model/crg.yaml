# CRG, the centre refinement graph (paper 3.3): scores 3D queries around MMG's coarse centres
# and refines them coarse-to-fine (balls r0 = 300 mm, step 200 -> 50 mm, then 3D NMS).
# search.mode=official gives the official code's one-level 8^3 cube (see crg_official.yaml).
defaults:
  - net: crg                  # the scorer: conf/model/net/crg.yaml (its visual input width
                               # comes from the module); model/net=<name> swaps it
  - /search/settings@search    # the typed search settings (mvgnn.models.search.SearchSettings)
  - _self_

_target_: mvgnn.models.crg.CRGModule
_convert_: all                 # plain dicts and lists for save_hyperparameters
_recursive_: false             # net: and optimizer: reach the module as configs (it builds them)
descriptor_radii_px: [24.0, 48.0]
descriptor_directions: 8
body_offsets_mm: []            # [[dx, dy, dz], ...] mm: the evidence is also read at query + offset
queries_per_frame: 256         # training queries per frame
positive_fraction: 0.8         # the paper: positives : negatives = 4 : 1
positive_sigma: 400.0          # mm per axis around a ground-truth centre
target_sigma: 200.0            # mm, target max_j exp(-|X - X_j|^2 / (2 sigma^2))
seed_fraction: 0.0             # not in the paper: this share of the training queries around
seed_sigma: 100.0              # where two 2D candidates' rays pass within seed_gap mm (the
seed_gap: 150.0                # search's pair seeds, mostly ghosts), jittered by seed_sigma mm
val_proposal_noise: 150.0      # mm; > 0: validation also searches from jittered GT centres
search: {}                     # the search settings: mvgnn.models.search.SearchSettings (its
                               # defaults, from the defaults list); override e.g. model.search.r0=250
lr_schedule: constant          # constant (the paper) | cosine: decays to 0 over the run's steps
optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 1.0e-4
