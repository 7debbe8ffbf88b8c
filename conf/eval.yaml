# mvgnn-eval: score person localisation (MMG + triangulation, or + CRG) and the poses
# (initial estimator, + PRG) on a data group's test frames; prints the tables and writes
# metrics.json and predictions.json into the run directory.
#   mvgnn-eval data=shelf pipeline=epi_tri                 (Epi + triangulation + shipped PRG)
#   mvgnn-eval data=shelf pipeline=mmg_crg                 (the paper's chain, shipped modules)
#   mvgnn-eval data=shelf mmg_checkpoint=MMG.ckpt refiner_checkpoint=CRG.ckpt prg_checkpoint=PRG.ckpt
#   mvgnn-eval data=synthetic_panoptic matcher=epipolar threshold=auto
#   mvgnn-eval -m experiment=table3                        (paper Table 3; table4, views_sweep, ...)
defaults:
  - _self_
  - pipeline_defaults    # matcher, checkpoints, estimator, ...: the chain's keys (conf/pipeline_defaults.yaml)
  - pipeline: null       # a named chain setting those keys together (conf/pipeline/)
  - pose_stage: null     # a named estimator + its PRG (conf/pose_stage/)
  - data: shelf
  - paths: default
  - hydra: default
  - experiment: null

task_name: eval
torch_threads: 1
seed: 0
frames: null            # at most this many test frames (null: all)
views: null             # evaluate with only these views of each frame (names or indices; null: all)
oracle_centres: false   # poses at the ground-truth roots (the pose stage alone, Table 4)
progress: true          # progress bars over the frames
# From the estimators' canonical15 joints to the ground truth's where they differ; on Shelf
# the head rule is fixed in advance: 4D-Association's, from the shoulders and head centre.
pose_mapping: canonical15_to_shelf14_4da
