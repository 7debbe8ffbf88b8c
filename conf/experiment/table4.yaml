# @package _global_
# Paper Table 4: MPJPE before and after PRG for three initial estimators (conf/pose_stage/:
# triangulation, heatmap fusion, the volumetric regressor; each with the PRG trained on its
# poses, all shipped), at the ground-truth roots (the pose stage alone) and at Epi + triangulated
# centres (threshold auto), on real Shelf (301 frames) and synthetic Panoptic scenes (300).
#   mvgnn-eval -m experiment=table4
#   mvgnn-collect-sweep multirun/eval/<date>/<time> --out experiments/results/table4_sweep.md
defaults:
  - override /pipeline: null   # the keys below, not the default chain's (which sets MMG, CRG, compile)
matcher: epipolar
threshold: auto
refiner_checkpoint: null
progress: false
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      data: shelf,synthetic_panoptic
      pose_stage: triangulation,heatmap_fusion,volumetric
      oracle_centres: true,false
