# @package _global_
# pipeline=realtime, and CRG also seeded where the rays of two 2D centre candidates of any
# two views pass within 150 mm (mvgnn.models.search.ray_pair_seeds): it finds the people MMG
# did not match, for about 1.8x the CRG queries at 4 people (experiments/results/bench.md).
# Seed gap and threshold chosen on synthetic validation scenes (seed 1), never on the test
# frames.
defaults:
  - realtime
  - _self_

search:
  pair_seed_gap: 150.0
  pair_seed_threshold: 0.5
  pair_seed_rays: all
