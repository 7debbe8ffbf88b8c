# The keys of the chain (mvgnn.pipeline.build_pipeline), shared by mvgnn-eval, mvgnn-infer,
# mvgnn-demo and mvgnn-bench: matcher -> optional centre refiner -> initial-pose estimator ->
# optional PRG. The pipeline group (conf/pipeline/: default, realtime_seeded, epi_tri, ...)
# sets them together, and every app's defaults list picks `pipeline: default` (the default
# chain, named in conf/pipeline/default.yaml); these values are what a preset leaves unset
# (~pipeline on the command line: these alone). Each is a command-line override too, e.g.
# matcher=epipolar threshold=0.8 prg_checkpoint=shipped. (torch_threads, the intra-op threads
# the chain runs with, is each app's own key.)
matcher: learned        # learned (needs mmg_checkpoint) | epipolar | ground_truth
mmg_checkpoint: null    # a trained MMGModule checkpoint; shipped: the packaged one (shipped:NAME)
threshold: null         # clustering threshold (null: the module's; auto: the best matching F1
                        # on 100 synthetic scenes of the data's rig, never the test frames;
                        # cached in $MVGNN_CACHE, else $XDG_CACHE_HOME/mvgnn or ~/.cache/mvgnn;
                        # MVGNN_CACHE=off: chosen afresh each time)
refiner: crg            # crg | mlp_baseline: the class of refiner_checkpoint
refiner_checkpoint: null  # null: triangulation only; shipped: the packaged CRG / MLP-Baseline
search:                 # CRG search settings to override (null: the checkpoint's); the keys of
                        # mvgnn.models.search.SearchSettings, where each is documented
  mode: null
  r0: null
  tau0: null
  radius_factor: null
  step_factor: null
  eps: null
  cube_half_width: null
  cube_points: null
  ray_step: null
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
compile: false          # true: CRG's network and evidence reads through torch.compile (its first
                        # frames compile; eagerly, after one warning, without a C++ compiler or
                        # where compiling fails)
checkpoints: null       # a checkpoints.yaml of mvgnn-train stages=[...] (stage -> checkpoint; relative
                        # paths from its folder): each entry puts its module in the chain, by
                        # the class of conf/model/<stage>.yaml: MMG -> matcher=learned +
                        # mmg_checkpoint, CRG / MLP-Baseline -> refiner + refiner_checkpoint,
                        # PRG -> prg_checkpoint, volumetric -> estimator. The file wins over
                        # the preset's keys; a key given on the command line wins over the file
