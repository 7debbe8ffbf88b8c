# The keys of the chain (mvgnn.pipeline.build_pipeline), shared by mvgnn-eval and mvgnn-infer:
# matcher -> optional centre refiner -> initial-pose estimator -> optional PRG. The pipeline
# group (conf/pipeline/: epi_tri, mmg_crg, ...) sets them together; each is a command-line
# override too, e.g. matcher=epipolar threshold=0.8 prg_checkpoint=shipped.
matcher: learned        # learned (needs mmg_checkpoint) | epipolar | ground_truth
mmg_checkpoint: null    # a trained MMGModule checkpoint; shipped: the packaged one (shipped:NAME)
threshold: null         # clustering threshold (null: the module's; auto: the best matching F1
                        # on 100 synthetic scenes of the data's rig, never the test frames)
refiner: crg            # crg | mlp_baseline: the class of refiner_checkpoint
refiner_checkpoint: null  # null: triangulation only; shipped: the packaged CRG / MLP-Baseline
search:                 # CRG search settings to override (null: the checkpoint's)
  mode: null
  r0: null
  tau0: null
  radius_factor: null
  step_factor: null
  eps: null
  nms_distance: null
  score_threshold: null
  pair_seed_gap: null
  pair_seed_threshold: null
  pair_seed_rays: null
  pair_seed_refine: null
  mean_radius: null
  mean_step: null
  mean_power: null
estimator:              # initial poses of the people found (null: localisation only)
  name: triangulation   # triangulation | heatmap_fusion | volumetric (+ checkpoint) | ground_truth
prg_checkpoint: null    # a trained PRGModule checkpoint (null: the initial poses; shipped)
person_threshold: null  # with PRG: drop people below this confidence (null: the checkpoint's)
device: cpu             # where the networks run: cpu | cuda | cuda:N (geometry and evidence stay on the CPU)
compile: false          # true: CRG's network and evidence reads through torch.compile (its first frames compile; needs a C++ compiler)
