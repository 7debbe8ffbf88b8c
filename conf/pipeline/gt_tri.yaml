# @package _global_
# Table 3 row GT + Triangulation: centre candidates matched by their ground-truth person
# (an oracle: needs labelled frames), triangulated; shipped PRG.
matcher: ground_truth
threshold: null
refiner_checkpoint: null
estimator: {name: triangulation}
prg_checkpoint: shipped
