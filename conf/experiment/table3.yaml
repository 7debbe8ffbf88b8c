# @package _global_
# Paper Table 3: the ablation of MMG and CRG, centre and pose columns, as one sweep: six
# localisation rows (conf/pipeline/: Epi / MMG / GT matching, triangulated or refined by the
# MLP-Baseline or CRG; each then the triangulation estimator + PRG) on the real Shelf
# detections (301 frames) and synthetic Panoptic scenes (300), with the shipped modules.
# Clustering thresholds: auto (chosen on synthetic scenes of each rig, never the test frames).
#   mvgnn-eval -m experiment=table3
#   mvgnn-collect-sweep multirun/eval/<date>/<time> --out experiments/results/table3_sweep.md
progress: false
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      data: shelf,synthetic_panoptic
      pipeline: epi_tri,mmg_tri,gt_tri,mmg_mlp,epi_crg,mmg_crg
