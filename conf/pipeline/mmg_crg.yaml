# @package _global_
# The paper's chain (Table 3 row MMG + CRG): the shipped MMG, CRG and PRG with the
# triangulation estimator.
matcher: learned
mmg_checkpoint: shipped
threshold: auto
refiner: crg
refiner_checkpoint: shipped
estimator: {name: triangulation}
prg_checkpoint: shipped
