# @package _global_
# The default chain: the one place that names it. Every app runs it without pipeline=...
# (mvgnn-eval, mvgnn-infer, mvgnn-demo, mvgnn-bench: their defaults lists say
# `pipeline: default`), and so does the Python API (mvgnn.PosePipeline.shipped(rig=frame),
# mvgnn.pipeline.default_settings()). It is the best shipped chain on the real Shelf
# detections: pipeline=realtime_seeded (MMG mmg_long + CRG crg_fused_seeds with ray-pair
# seeds + triangulation + PRG, CRG compiled; PCP3D 97.9 with mvgnn-eval data=shelf).
# To make another chain the default, name it here.
defaults:
  - realtime_seeded
  - _self_
