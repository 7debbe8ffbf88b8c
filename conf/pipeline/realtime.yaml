# @package _global_
# The paper's chain for real time on a CPU:
# - MMG: the shipped MMG trained 5x longer (mmg_long: same-person matching F1 79 against 69
#   on synthetic validation scenes, half the false proposals; centre mAP 36.4 -> 39.4 there);
# - CRG: the shipped CRG that also reads the evidence in world space (model=crg_fused),
#   trained with a quarter of its queries at ray-pair seeds on 6,000 scenes (crg_fused_seeds:
#   centre mAP 39.4 -> 42.4 on synthetic validation scenes against crg_fused, trained without
#   them on 2,000). Its
#   search: one coarse level (the 19 lattice points at 200 mm steps within 300 mm of each
#   proposal), then each centre found (down to half the score threshold) moves to the
#   confidence^3-weighted mean of a 250 mm ball around it (81 points at 100 mm), scored by the
#   ball's best point (mvgnn.models.search.weighted_mean_refinement, not in the paper). It
#   replaces the finer levels of the paper's search for 9 % more queries and adds 7 centre
#   mAP on synthetic validation scenes (29.4 -> 36.4 with the shipped MMG;
#   experiments/results/bench.md). search.eps=50 search.mean_radius=0 restores the paper's
#   levels (with the 0.5 shrink of experiments/results/crg_search_sweep.md: 200 -> 100 -> 50
#   mm);
# - the triangulation estimator and the shipped PRG;
# - CRG's network and evidence reads through torch.compile (compile: true; faster CRG, the
#   same results, experiments/results/bench.md; its first frames compile; compile=false
#   runs eagerly).
matcher: learned
mmg_checkpoint: shipped:mmg_long
threshold: auto
refiner: crg
refiner_checkpoint: shipped:crg_fused_seeds
search:
  step_factor: 0.5
  eps: 200.0
  mean_radius: 250.0
  mean_step: 100.0
  mean_power: 3.0
estimator: {name: triangulation}
prg_checkpoint: shipped
compile: true
