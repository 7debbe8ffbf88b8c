# @package _global_
# The CRG search sweep of issue 5: accuracy and queries per frame against the initial step
# tau0 and the final step eps (the paper: 200 mm, 50 mm), on synthetic Panoptic scenes.
#   mvgnn-eval -m experiment=crg_search_sweep pipeline=mmg_crg
#   python experiments/collect_sweep.py multirun/eval/<date>/<time>
defaults:
  - override /data: synthetic_panoptic

frames: 100
data:
  test_size: 100
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      search.tau0: 100,200,300
      search.eps: 25,50,100
