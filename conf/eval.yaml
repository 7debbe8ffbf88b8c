# mvgnn-eval: score person localisation (MMG + triangulation, or + CRG) on a data group's
# test frames; prints the table and writes metrics.json into the run directory.
#   mvgnn-eval data=shelf mmg_checkpoint=MMG.ckpt crg_checkpoint=CRG.ckpt
#   mvgnn-eval data=synthetic_panoptic matcher=epipolar threshold=0.7
#   mvgnn-eval -m experiment=crg_search_sweep mmg_checkpoint=... crg_checkpoint=...
defaults:
  - _self_
  - data: shelf
  - paths: default
  - hydra: default
  - experiment: null

task_name: eval
torch_threads: 1
seed: 0
frames: null            # at most this many test frames (null: all)
matcher: learned        # learned (needs mmg_checkpoint) | epipolar | ground_truth
mmg_checkpoint: null    # a trained MMGModule checkpoint
threshold: null         # clustering threshold (null: the module's)
refiner: crg            # crg | mlp_baseline: the class of refiner_checkpoint
refiner_checkpoint: null  # null: triangulation only
search:                 # CRG search settings to override (null: the checkpoint's)
  mode: null
  r0: null
  tau0: null
  radius_factor: null
  step_factor: null
  eps: null
  nms_distance: null
  score_threshold: null
