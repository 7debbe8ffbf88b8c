# Detection noise model fitted to Shelf OpenPose BODY_25 detections (shared/data/shelf/4d_association), frames 0-149, by experiments/fit_noise_model.py --per-view-only:
# every error independent per view (no offset_mm), the model shipped before the shared 3D offset.
# Use it with data.noise=<this file>. Made by: python experiments/fit_noise_model.py
jitter_px: [4.88, 7.43, 6.9, 4.04, 5.85, 10.1, 4.78, 7.51, 6.37, 5.79, 8.1, 9.27, 8.37, 7.72, 7.63]
bias_px: [10.6, 16.0, 19.6, 9.94, 0.0, 0.0, 19.4, 6.65, 0.0, 13.8, 0.0, 0.0, 22.9, 2.16, 1.09]
miss_rate: [0.0, 0.204, 0.0, 0.00164, 0.0644, 0.101, 0.0, 0.0, 0.0208, 0.0, 0.23, 0.236, 0.0, 0.00919,
  0.0233]
false_rate: [0.0419, 0.109, 0.129, 0.13, 0.0813, 0.119, 0.136, 0.0794, 0.0548, 0.0663, 0.0922, 0.0743,
  0.098, 0.0407, 0.0794]
true_score_mean: [0.827, 0.832, 0.687, 0.825, 0.835, 0.81, 0.674, 0.74, 0.73, 0.797, 0.847, 0.772, 0.669,
  0.736, 0.746]
reference_depth_mm: 3600.0
jitter_depth_exponent: -1.53
person_miss_rate: 0.0477
outlier_rate: 0.125
outlier_scale: 3.0
false_near_fraction: 0.0
false_near_sigma_px: 60.0
false_person_rate: 0.725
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
occlusion_miss_rate: 0.149
occlusion_jitter_scale: 3.65
occlusion_score_scale: 1.0
truncation_margin_px: 0.0
fitted_on: Shelf OpenPose BODY_25 detections (shared/data/shelf/4d_association), frames 0-149, by experiments/fit_noise_model.py
