# @package _global_
# The paper's chain for real time on a CPU: the shipped MMG, the shipped CRG that also reads
# the evidence in world space (model=crg_fused), the triangulation estimator and the shipped
# PRG. CRG's search: one coarse level (the 19 lattice points at 200 mm steps within 300 mm
# of each proposal), then each centre found (down to half the score threshold) moves to the
# confidence^3-weighted mean of a 250 mm ball around it (81 points at 100 mm), scored by the
# ball's best point (mvgnn.models.search.weighted_mean_refinement, not in the paper). It
# replaces the finer levels of the paper's search for 9 % more queries and adds 7 centre mAP
# on synthetic validation scenes (29.4 -> 36.4; experiments/results/bench.md).
# search.eps=50 search.mean_radius=0 restores the paper's levels (with the 0.5 shrink of
# experiments/results/crg_search_sweep.md: 200 -> 100 -> 50 mm).
matcher: learned
mmg_checkpoint: shipped
threshold: auto
refiner: crg
refiner_checkpoint: shipped:crg_fused
search:
  step_factor: 0.5
  eps: 200.0
  mean_radius: 250.0
  mean_step: 100.0
  mean_power: 3.0
estimator: {name: triangulation}
prg_checkpoint: shipped
