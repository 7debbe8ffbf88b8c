# @package _global_
# The shipped volumetric (V2V) estimator and the PRG trained on its poses (shipped).
estimator: {name: volumetric, checkpoint: shipped}
prg_checkpoint: shipped:prg_volumetric
