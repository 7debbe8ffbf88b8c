# @package _global_
# The learning-free heatmap-fusion estimator and the PRG trained on its poses (shipped).
# The estimator is a Hydra _target_ (mvgnn.models.estimators.build_estimator); name: null
# clears the short form {name: ...} that the pipeline presets set.
estimator:
  name: null
  _target_: mvgnn.models.heatmap_fusion.HeatmapFusionPoseEstimator
prg_checkpoint: shipped:prg_heatmap_fusion
