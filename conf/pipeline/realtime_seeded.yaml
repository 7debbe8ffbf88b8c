# @package _global_
# pipeline=realtime, and CRG also seeded where the rays of two 2D centre candidates of any
# two views pass within 200 mm (mvgnn.models.search.ray_pair_seeds): it finds the people MMG
# did not match, for about 1.4x the CRG queries at 4 people (experiments/results/bench.md).
# Each seed is scored alone; those scoring >= 0.2 go through the coarse level and the
# weighted mean like MMG's proposals. The CRG (crg_fused_seeds) was trained on such seeds and
# rejects most ghosts where two people's rays cross, which is why the threshold can be this
# low. Gap, threshold and refinement were chosen on synthetic validation scenes (seed 1,
# never the test frames), centre mAP there:
#   crg_fused, the earlier settings (gap 150, from 0.5, unrefined): 46.4;
#   crg_fused_seeds, same settings: 51.9;
#   crg_fused_seeds, from 0.2: 53.1; + refined: 54.7; + gap 200 (these settings): 55.2;
#   crg_fused_seeds trained on 6,000 scenes instead of 4,000 (shipped): 56.4.
# Refining the seeds costs CRG queries (experiments/results/bench.md has the times).
defaults:
  - realtime
  - _self_

search:
  pair_seed_gap: 200.0
  pair_seed_threshold: 0.2
  pair_seed_rays: all
  pair_seed_refine: true
