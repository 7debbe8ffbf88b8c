# Detection noise model fitted to Shelf OpenPose BODY_25 detections (shared/data/shelf/4d_association), frames 0-149, by experiments/fit_noise_model.py.
# Made by: python experiments/fit_noise_model.py --model-out /tmp/nf/new.yaml --report /tmp/nf/new.md
jitter_px: [0.366, 0.851, 0.519, 0.31, 2.74, 3.96, 0.476, 5.86, 4.84, 1.89, 3.8, 4.63, 0.68, 5.76, 6.42]
bias_px: [6.95, 2.96, 9.86, 5.89, 0.0, 0.0, 9.05, 2.78, 0.0, 9.37, 0.0, 2.03, 12.9, 1.71, 1.43]
offset_mm: [26.2, 50.3, 42.5, 24.8, 16.9, 37.0, 40.7, 25.8, 12.2, 32.9, 25.7, 22.8, 49.5, 18.3, 21.8]
miss_rate: [0.0, 0.187, 0.0, 0.0, 0.0726, 0.124, 0.0, 0.0, 0.0199, 0.0, 0.24, 0.244, 0.0, 0.00521, 0.0136]
false_rate: [0.0492, 0.105, 0.145, 0.13, 0.0773, 0.133, 0.14, 0.0832, 0.0488, 0.0771, 0.0932, 0.0744,
  0.102, 0.0354, 0.0833]
true_score_mean: [0.824, 0.833, 0.686, 0.824, 0.832, 0.813, 0.671, 0.743, 0.731, 0.795, 0.848, 0.772,
  0.666, 0.736, 0.742]
reference_depth_mm: 3600.0
jitter_depth_exponent: -2.31
person_miss_rate: 0.0388
outlier_rate: 0.0979
outlier_scale: 3.0
false_near_fraction: 0.0
false_near_sigma_px: 60.0
false_person_rate: 0.724
false_person_joint_rate: 0.898
false_person_min_depth_mm: 2400.0
false_person_max_depth_mm: 4700.0
true_score_concentration: 10.9
false_score_mean: 0.328
false_score_concentration: 19.6
occlusion_torso_radius_mm: 150.0
occlusion_head_radius_mm: 100.0
occlusion_limb_radius_mm: 60.0
occlusion_depth_margin_mm: 200.0
occlusion_miss_rate: 0.2
occlusion_jitter_scale: 8.72
occlusion_score_scale: 1.0
truncation_margin_px: 0.0
fitted_on: Shelf OpenPose BODY_25 detections (shared/data/shelf/4d_association), frames 0-149, by experiments/fit_noise_model.py
