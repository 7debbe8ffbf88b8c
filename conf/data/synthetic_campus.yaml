# Synthetic scenes in the Campus rig (3 wide outdoor cameras, 360 x 288 px): 1-9 people from
# the shipped pose bank, 2D evidence from the detection noise model (fitted on Shelf; no real
# Campus detections ship with the data).
# The settings are synthetic.yaml's (every key is documented there) but for these.
defaults:
  - synthetic
  - _self_

rig: campus                # a shipped rig name, or a calibration file (see synthetic.yaml)
sampler:
  max_people: 9
