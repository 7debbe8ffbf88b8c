# @package _global_
# The learning-free triangulation estimator and the PRG trained on its poses (shipped).
# The estimator is a Hydra _target_ (mvgnn.models.estimators.build_estimator); name: null
# clears the short form {name: ...} that the pipeline presets set.
estimator:
  name: null
  _target_: mvgnn.models.initial_pose.TriangulationPoseEstimator
prg_checkpoint: shipped
