#!/usr/bin/env bash
# Trains the modules of experiments/results/table4_prg.md on synthetic Shelf-rig scenes only:
# the volumetric regressor, then one PRG per initial estimator (Adam lr 1e-3; the paper's 5e-5
# is the config default), then scores them (Table 4 and Table 3's pose columns). The sizes are
# what fitted a shared 2-core CPU in one session: about 35 + 40 + 25 + 30 minutes there.
set -euo pipefail
out=${1:-outputs/table4}
prg="model=prg model.optimizer.lr=1e-3 trainer.enable_progress_bar=false"
mvgnn-train model=volumetric data.train_size=2000 data.val_size=200 trainer.max_epochs=4 \
    hydra.run.dir=$out/volumetric
vol=$out/volumetric/checkpoints/last.ckpt
mvgnn-train $prg data.train_size=2000 data.val_size=200 trainer.max_epochs=12 \
    hydra.run.dir=$out/prg_triangulation
mvgnn-train $prg data.train_size=1000 data.val_size=100 trainer.max_epochs=8 \
    model.initial_estimator.name=heatmap_fusion hydra.run.dir=$out/prg_heatmap_fusion
mvgnn-train $prg data.train_size=1000 data.val_size=100 trainer.max_epochs=8 \
    model.initial_estimator.name=volumetric +model.initial_estimator.checkpoint=$vol \
    hydra.run.dir=$out/prg_volumetric
python experiments/table4_prg.py --volumetric $vol \
    --prg triangulation=$out/prg_triangulation/checkpoints/last.ckpt \
    heatmap_fusion=$out/prg_heatmap_fusion/checkpoints/last.ckpt \
    volumetric=$out/prg_volumetric/checkpoints/last.ckpt
# Table 3's pose columns need the Table 3 modules (experiments/train_table3_modules.sh).
t3=${2:-outputs/table3}
python experiments/table3_poses.py --mmg $t3/mmg/checkpoints/last.ckpt \
    --crg $t3/crg/checkpoints/last.ckpt --mlp $t3/mlp/checkpoints/last.ckpt \
    --prg $out/prg_triangulation/checkpoints/last.ckpt
