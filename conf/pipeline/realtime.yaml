# @package _global_
# The paper's chain for real time on a CPU: the shipped MMG, the shipped CRG that also reads
# the evidence in world space (model=crg_fused: the same cost as the paper's CRG, more
# accurate), the triangulation estimator and the shipped PRG, with the cheaper CRG search of
# experiments/results/crg_search_sweep.md (the lattice step shrinks by 0.5 per level instead
# of the paper's 0.25: 3 levels 200 -> 100 -> 50 mm, 2.5x fewer queries, the same accuracy).
matcher: learned
mmg_checkpoint: shipped
threshold: auto
refiner: crg
refiner_checkpoint: shipped:crg_fused
search:
  step_factor: 0.5
estimator: {name: triangulation}
prg_checkpoint: shipped
