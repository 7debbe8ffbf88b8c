# @package _global_
# Table 3 row MMG + Triangulation: the shipped MMG, triangulated centres, shipped PRG.
matcher: learned
mmg_checkpoint: shipped
threshold: auto
refiner_checkpoint: null
estimator: {name: triangulation}
prg_checkpoint: shipped
