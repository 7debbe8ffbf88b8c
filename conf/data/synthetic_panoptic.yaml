# Synthetic scenes in the real Panoptic calibration (session 160906_band1, the 5 standard HD
# cameras, world remapped to z up): 1-5 people from the shipped pose bank, evidence from the
# detection noise model.
# Train here, evaluate with data=panoptic (the 20 ground-truth frames, same cameras).
# The settings are synthetic.yaml's (every key is documented there) but for these.
defaults:
  - synthetic
  - _self_

rig: panoptic/160906_band1/calibration_160906_band1.json  # under the data root
cameras: ["00_03", "00_06", "00_12", "00_13", "00_23"]  # HD cameras, in view order
z_up: true                 # Panoptic stores a y-down world
test_size: 300             # the protocol of experiments/results/table3_*.md, table4_prg.md
