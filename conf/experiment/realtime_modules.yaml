# @package _global_
# Retrain the modules of pipeline=realtime and realtime_seeded (shipped as mmg_long,
# crg_fused_seeds and prg; mvgnn/assets/checkpoints) with the schedules that made them, two
# at a time on the 2 CPU cores: CRG in one process, MMG then PRG in the other
# (experiments/results/bench.md, "Training time", has the wall clock). E.g.
#   mvgnn-train experiment=realtime_modules
#   mvgnn-train experiment=realtime_modules stage_jobs=1      (one after the other)
# The stages' checkpoints are listed in <output_dir>/checkpoints.yaml.
stages: [mmg, crg_fused_seeds, prg]
stage_jobs: 2
stage_overrides:
  mmg: [model.centre_source=evidence, trainer.max_epochs=24, data.train_size=4000,
        data.val_size=200, model.optimizer.lr=1e-3]
  crg_fused_seeds: [trainer.max_epochs=6, data.train_size=6000, data.val_size=100,
                    model.optimizer.lr=1e-3]
  prg: [trainer.max_epochs=12, data.train_size=2000, data.val_size=200, model.optimizer.lr=1e-3]
