# @package _global_
# The learning-free heatmap-fusion estimator and the PRG trained on its poses (shipped).
estimator: {name: heatmap_fusion}
prg_checkpoint: shipped:prg_heatmap_fusion
