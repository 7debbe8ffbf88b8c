# @package _global_
# pipeline=realtime, and CRG also seeded where the rays of two 2D centre candidates of any
# two views pass within 150 mm (mvgnn.models.search.ray_pair_seeds): it finds the people MMG
# did not match, for about 1.7x the CRG queries at 4 people (experiments/results/bench.md).
# The seeds are scored with the coarse level's queries, in the same call, and those kept skip
# that level (pair_seed_refine: false): the weighted mean moves them. That is 1.14x faster
# than giving them the coarse level (one scorer call and 19 queries a seed fewer) for 0.25
# centre mAP less (46.6 -> 46.4). Seed gap, threshold and refinement chosen on synthetic
# validation scenes (seed 1), never on the test frames. Since 2026-12-18 the CRG has been
# trained on such seeds (crg_fused_seeds) and rejects the ghosts where two people's rays
# cross, so a seed is kept from confidence 0.2 (0.5 before): validation centre mAP 51.9 ->
# 53.1 at 0.2, 46.4 with crg_fused at 0.5.
defaults:
  - realtime
  - _self_

search:
  pair_seed_gap: 150.0
  pair_seed_threshold: 0.2
  pair_seed_rays: all
  pair_seed_refine: false
