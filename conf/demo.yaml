# mvgnn-demo: the README's main job. Nothing outside the repo is needed: the shipped Shelf
# rig, pose bank and trained modules; with the real data found (data_root, default
# $MVGNN_DATA or ../shared/data) it also scores on the real Shelf detections. The chain is the
# default one (conf/pipeline/default.yaml), or any pipeline=... and chain key, as in mvgnn-eval.
#   mvgnn-demo
#   mvgnn-demo train=true          (retrain the chain's MMG, CRG and PRG first: about 40 min on 2 cores)
#   mvgnn-demo pipeline=epi_tri train_experiment=shipped_modules train=true
#   mvgnn-demo scenes=100 pictures=false data_root=/path/to/data
defaults:
  - pipeline_defaults    # the chain's keys (conf/pipeline_defaults.yaml)
  - pipeline: default    # the default chain (conf/pipeline/default.yaml)
  - paths: default      # where a run writes (conf/paths/)
  - hydra: default
  - _self_               # last: compile below wins over the chain's

task_name: demo         # names the run directory: outputs/<task_name>/<date>/<time>
people: 3               # people in the triangulation scene
noise_px: 2.0           # pixel noise there (std, px)
outliers: 0.1           # share of outlier observations there (60-150 px off)
seed: 0                 # seeds the synthetic scenes
scenes: 20              # synthetic Shelf-rig test scenes for the whole chain
data_root: null         # real-data root (null: $MVGNN_DATA or ../shared/data)
pictures: true          # PNGs of a synthetic scene (and a real Shelf frame) into <run dir>/pictures
train: false            # retrain the modules first (mvgnn-train experiment=<train_experiment>) and
                        # use them (checkpoints=<run dir>/train/checkpoints.yaml)
train_experiment: realtime_modules  # the default chain's modules (mmg_long, crg_fused_seeds, prg,
                        # two at once); shipped_modules: those of pipeline=epi_tri / mmg_crg
train_overrides: []     # mvgnn-train overrides for train=true, e.g. [data.train_size=500] or
                        # [stage_jobs=1] (one module at a time)
torch_threads: 1        # small graphs: a second thread costs more than it brings (null: torch's default)
compile: false          # the demo's ~320 frames: compiling CRG (its first frames) costs more than
                        # it saves here, for the same figures (compile=true to compile)
