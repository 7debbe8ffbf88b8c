# @package _global_
# Table 3 row MMG + MLP-Baseline: the shipped MMG, centres refined by the shipped MLP-Baseline
# (CRG's search with an MLP in place of the graph), shipped PRG.
matcher: learned
mmg_checkpoint: shipped
threshold: auto
refiner: mlp_baseline
refiner_checkpoint: shipped
estimator: {name: triangulation}
prg_checkpoint: shipped
