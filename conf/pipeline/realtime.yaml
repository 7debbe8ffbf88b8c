# @package _global_
# The paper's chain (shipped MMG, CRG, PRG; triangulation estimator) with the cheaper CRG
# search of experiments/results/crg_search_sweep.md: the lattice step shrinks by 0.5 per
# level instead of the paper's 0.25 (3 levels 200 -> 100 -> 50 mm), 2.5x fewer queries at
# the same accuracy (Shelf centre mAP 31.6 vs 31.8, synthetic Panoptic 33.9 vs 33.4).
matcher: learned
mmg_checkpoint: shipped
threshold: auto
refiner: crg
refiner_checkpoint: shipped
search:
  step_factor: 0.5
estimator: {name: triangulation}
prg_checkpoint: shipped
