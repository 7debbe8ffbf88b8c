# mvgnn-demo: the README's main job. Nothing outside the repo is needed: the shipped Shelf
# rig, pose bank and trained modules; with the real data found (data_root, default
# $MVGNN_DATA or ../shared/data) it also scores on the real Shelf detections.
#   mvgnn-demo
#   mvgnn-demo train=true          (retrain MMG, CRG and PRG first: about 30 min on 2 cores)
#   mvgnn-demo scenes=100 pictures=false data_root=/path/to/data
defaults:
  - _self_
  - paths: default
  - hydra: default

task_name: demo
people: 3               # people in the triangulation scene
noise_px: 2.0           # pixel noise there (std, px)
outliers: 0.1           # share of outlier observations there (60-150 px off)
seed: 0
scenes: 20              # synthetic Shelf-rig test scenes for the whole chain
data_root: null         # real-data root (null: $MVGNN_DATA or ../shared/data)
pictures: true          # PNGs of a synthetic scene (and a real Shelf frame) into <run dir>/pictures
train: false            # retrain the modules first (experiment=shipped_modules) and use them
train_overrides: []     # mvgnn-train overrides for train=true, e.g. [data.train_size=500] or
                        # [stage_jobs=2] (two modules at once)
torch_threads: 1        # small graphs: a second thread costs more than it brings
