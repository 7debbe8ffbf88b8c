# @package _global_
# The shipped volumetric (V2V) estimator and the PRG trained on its poses (shipped).
# The estimator is a Hydra _target_ (mvgnn.models.estimators.build_estimator); name: null
# clears the short form {name: ...} that the pipeline presets set.
estimator:
  name: null
  _target_: mvgnn.models.estimators.volumetric_estimator
  checkpoint: shipped      # a VolumetricPoseModule checkpoint (shipped: the packaged one)
prg_checkpoint: shipped:prg_volumetric
