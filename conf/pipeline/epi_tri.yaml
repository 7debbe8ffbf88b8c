# @package _global_
# Epi matching + triangulated centres, the triangulation estimator, the shipped PRG
# (the best chain on real Shelf: PCP3D 96.8; prg_checkpoint=null for the learning-free chain).
matcher: epipolar
threshold: auto
refiner_checkpoint: null
estimator: {name: triangulation}
prg_checkpoint: shipped
