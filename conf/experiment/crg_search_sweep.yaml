# @package _global_
# The CRG search sweep: accuracy and queries per frame against the initial step
# tau0 and the final step eps (the paper: 200 mm, 50 mm), on synthetic Panoptic scenes.
#   mvgnn-eval -m experiment=crg_search_sweep pipeline=mmg_crg
#   mvgnn-collect-sweep multirun/eval/<date>/<time>
defaults:
  - panoptic_100     # 100 synthetic Panoptic test scenes
  - _self_

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      search.tau0: 100,200,300
      search.eps: 25,50,100
