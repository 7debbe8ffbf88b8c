# Synthetic scenes in the Shelf rig (5 cameras, 1032 x 776 px): 1-5 people from the shipped
# pose bank, 2D evidence from the detection noise model fitted to the real Shelf detections.
# Train here, evaluate with data=shelf (the real detections of the same rig).
# The settings are synthetic.yaml's (every key is documented there); this file names the rig.
defaults:
  - synthetic
  - _self_

rig: shelf                 # a shipped rig name, or a calibration file (see synthetic.yaml)
