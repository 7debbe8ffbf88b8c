# @package _global_
# The first 100 synthetic Panoptic test scenes: the setting the CRG search sweeps and the
# views sweep start from (crg_search_sweep, crg_shrink_sweep, views_sweep), on its own e.g.
#   mvgnn-eval experiment=panoptic_100 pipeline=mmg_crg
defaults:
  - override /data: synthetic_panoptic

frames: 100
data:
  test_size: 100
