# @package _global_
# Table 3 row Epi + CRG: Epi matching, centres refined by the shipped CRG, shipped PRG.
matcher: epipolar
threshold: auto
refiner: crg
refiner_checkpoint: shipped
estimator: {name: triangulation}
prg_checkpoint: shipped
