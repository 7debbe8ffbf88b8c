# @package _global_
# The learning-free triangulation estimator and the PRG trained on its poses (shipped).
estimator: {name: triangulation}
prg_checkpoint: shipped
