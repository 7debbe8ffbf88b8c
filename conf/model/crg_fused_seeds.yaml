# model=crg_fused trained with a quarter of its queries around the points where the rays of
# two 2D centre candidates of the frame pass within 150 mm (jittered by 100 mm per axis): the
# seeds that pipeline=realtime_seeded scores, most of them ghosts where two people's rays
# cross. Uniform negatives almost never land there, so crg_fused had not learnt to reject
# them. Seed share and jitter chosen on synthetic validation scenes (seed 1;
# experiments/results/bench.md). The realtime chains' CRG (shipped: crg_fused_seeds, trained
# on 6,000 scenes: mvgnn-train experiment=realtime_modules).
defaults:
  - crg_fused
  - _self_

seed_fraction: 0.25
seed_sigma: 100.0
seed_gap: 150.0
