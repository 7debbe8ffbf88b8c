# mvgnn-eval: score person localisation (MMG + triangulation, or + CRG) and the poses
# (initial estimator, + PRG) on a data group's test frames; prints the tables and writes
# metrics.json and predictions.json into the run directory.
#   mvgnn-eval data=shelf                                  (the default chain, pipeline=realtime_seeded)
#   mvgnn-eval data=shelf pipeline=epi_tri                 (Epi + triangulation + shipped PRG)
#   mvgnn-eval data=shelf checkpoints=RUN/checkpoints.yaml (the modules mvgnn-train stages=[...] wrote)
#   mvgnn-eval data=shelf pipeline=mmg_crg                 (the paper's chain, shipped modules)
#   mvgnn-eval data=shelf mmg_checkpoint=MMG.ckpt refiner_checkpoint=CRG.ckpt prg_checkpoint=PRG.ckpt
#   mvgnn-eval data=synthetic_panoptic matcher=epipolar threshold=auto
#   mvgnn-eval -m experiment=table3                        (paper Table 3; table4, views_sweep, ...)
defaults:
  - _self_
  - pipeline_defaults    # matcher, checkpoints, estimator, ...: the chain's keys (conf/pipeline_defaults.yaml)
  - pipeline: default    # a named chain setting those keys together (conf/pipeline/;
                         # default: the default chain, conf/pipeline/default.yaml)
  - pose_stage: null     # a named estimator + its PRG (conf/pose_stage/)
  - data: shelf          # the frames scored: real Shelf, or synthetic scenes (conf/data/)
  - paths: default       # where a run writes (conf/paths/)
  - hydra: default
  - experiment: null     # a named setting or sweep, e.g. a table of the paper (conf/experiment/)

task_name: eval         # names the run directory: outputs/<task_name>/<date>/<time>
torch_threads: 1        # intra-op threads (null: torch's default)
seed: 0                 # seeds torch (null: unseeded)
frames: null            # at most this many test frames (null: all)
views: null             # evaluate with only these views of each frame (names or indices; null: all)
oracle_centres: false   # poses at the ground-truth roots (the pose stage alone, Table 4)
progress: true          # progress over the frames: bars on a terminal, else a log line every 10 %
overwrite: false        # true: replace an earlier run's outputs in the same run directory (hydra.run.dir); false: refuse
# From the estimators' canonical15 joints to the ground truth's where they differ; on Shelf
# the head rule is fixed in advance: 4D-Association's, from the shoulders and head centre
# (null: none, for ground truth in the estimators' joints).
pose_mapping: canonical15_to_shelf14_4da
