# @package _global_
# The CRG search sweep, second half: the shrink factors of the ball radius
# (gamma, the paper 0.6) and of the lattice step (gamma', the paper 0.25).
#   mvgnn-eval -m experiment=crg_shrink_sweep pipeline=mmg_crg
defaults:
  - panoptic_100     # 100 synthetic Panoptic test scenes
  - _self_

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      search.radius_factor: 0.4,0.6,0.8
      search.step_factor: 0.25,0.5
