# CRG reading the evidence in world space too, for the realtime chain: besides the
# paper's ring of pixel offsets (here one ring of 4 at 24 px), each view's node reads the
# evidence where a standing person's head, shoulders, knees and feet would be if the query
# were their pelvis (a vertical column of 5 points) and on a 150 mm circle around it (8),
# and every node also gets the mean of its query's descriptors over the views that see it
# (the fused evidence a volumetric detector reads). 18 reads a view, as many as the paper's
# 17, so it costs what the paper's CRG costs. Trained with 4x the queries, positives nearer
# the centres and a narrower target (experiments/results/bench.md has the probes that chose
# this, on synthetic validation scenes).
defaults:
  - crg
  - _self_

descriptor_radii_px: [24.0]
descriptor_directions: 4
body_offsets_mm:
  - [0.0, 0.0, 250.0]          # the column: chest, shoulders, head ...
  - [0.0, 0.0, 500.0]
  - [0.0, 0.0, 750.0]
  - [0.0, 0.0, -400.0]         # ... knees, feet
  - [0.0, 0.0, -750.0]
  - [150.0, 0.0, 0.0]          # the hips' circle, 8 directions
  - [106.0, 106.0, 0.0]
  - [0.0, 150.0, 0.0]
  - [-106.0, 106.0, 0.0]
  - [-150.0, 0.0, 0.0]
  - [-106.0, -106.0, 0.0]
  - [0.0, -150.0, 0.0]
  - [106.0, -106.0, 0.0]
net:
  view_mean_embed: 16
queries_per_frame: 1024
positive_sigma: 250.0
target_sigma: 120.0
search:
  score_threshold: 0.3         # its narrower target's confidences run lower than the paper's
