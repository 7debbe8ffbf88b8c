# mvgnn-eval: score person localisation (MMG + triangulation, or + CRG) and the poses
# (initial estimator, + PRG) on a data group's test frames; prints the tables and writes
# metrics.json and predictions.json into the run directory.
#   mvgnn-eval data=shelf mmg_checkpoint=MMG.ckpt refiner_checkpoint=CRG.ckpt prg_checkpoint=PRG.ckpt
#   mvgnn-eval data=synthetic_panoptic matcher=epipolar threshold=0.7
#   mvgnn-eval data=shelf mmg_checkpoint=shipped refiner_checkpoint=shipped prg_checkpoint=shipped
#   mvgnn-eval -m experiment=crg_search_sweep mmg_checkpoint=... refiner_checkpoint=...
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
views: null             # evaluate with only these views of each frame (names or indices; null: all)
matcher: learned        # learned (needs mmg_checkpoint) | epipolar | ground_truth
mmg_checkpoint: null    # a trained MMGModule checkpoint; shipped: the packaged one
threshold: null         # clustering threshold (null: the module's)
refiner: crg            # crg | mlp_baseline: the class of refiner_checkpoint
refiner_checkpoint: null  # null: triangulation only; shipped: the packaged CRG
search:                 # CRG search settings to override (null: the checkpoint's)
  mode: null
  r0: null
  tau0: null
  radius_factor: null
  step_factor: null
  eps: null
  nms_distance: null
  score_threshold: null
estimator:              # initial poses of the people found (null: localisation only)
  name: triangulation   # triangulation | heatmap_fusion | volumetric (+ checkpoint) | ground_truth
prg_checkpoint: null    # a trained PRGModule checkpoint (null: the initial poses; shipped)
person_threshold: null  # with PRG: drop people below this confidence (null: the checkpoint's)
# From the estimators' canonical15 joints to the ground truth's where they differ; on Shelf
# the head rule is fixed in advance: 4D-Association's, from the shoulders and head centre.
pose_mapping: canonical15_to_shelf14_4da
