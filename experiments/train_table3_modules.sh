#!/usr/bin/env bash
# Trains the modules of experiments/results/table3_centres.md on synthetic Shelf-rig scenes
# only (2,000 scenes per epoch, Adam lr 1e-3; the paper's 1e-4 is the config default), then
# scores them. About 20 minutes on 2 CPU cores.
set -euo pipefail
out=${1:-outputs/table3}
common="data.train_size=2000 data.val_size=200 model.optimizer.lr=1e-3"
mvgnn-train model=mmg model.centre_source=evidence trainer.max_epochs=10 $common hydra.run.dir=$out/mmg
mvgnn-train model=crg trainer.max_epochs=8 $common data.val_size=100 hydra.run.dir=$out/crg
mvgnn-train model=mlp_baseline trainer.max_epochs=8 $common data.val_size=100 hydra.run.dir=$out/mlp
python experiments/table3_centres.py --mmg $out/mmg/checkpoints/last.ckpt \
    --crg $out/crg/checkpoints/last.ckpt --mlp $out/mlp/checkpoints/last.ckpt \
    --datasets shelf synthetic_panoptic
