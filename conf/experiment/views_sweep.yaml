# @package _global_
# Paper Table A1: modules trained with 5 views evaluated with 5, 4 and 3 views of the same
# synthetic Panoptic scenes, without retraining (HD cameras 3, 6, 12, 13, 23 -> 6, 12, 13, 23
# -> 6, 12, 23; paper pose mAP 98.10 / 97.65 / 91.60).
#   mvgnn-eval -m experiment=views_sweep pipeline=mmg_crg
#   mvgnn-collect-sweep multirun/eval/<date>/<time>
defaults:
  - panoptic_100     # 100 synthetic Panoptic test scenes
  - _self_

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      views: "[00_03,00_06,00_12,00_13,00_23],[00_06,00_12,00_13,00_23],[00_06,00_12,00_23]"
