# @package _global_
# Retrain the shipped MMG, CRG and PRG (mvgnn/assets/checkpoints) with the schedules that
# made them, one after the other, on synthetic Shelf-rig scenes (2 CPU cores: about 3, 8 and
# 20 minutes). Command-line overrides apply to every stage and win over these, e.g.
#   mvgnn-train experiment=shipped_modules
#   mvgnn-train experiment=shipped_modules data=synthetic data.rig=/path/to/my_rig.yaml
# The stages' checkpoints are listed in <output_dir>/checkpoints.yaml.
stages: [mmg, crg, prg]
stage_overrides:
  mmg: [model.centre_source=evidence, trainer.max_epochs=10, data.train_size=2000,
        data.val_size=200, model.optimizer.lr=1e-3]
  crg: [trainer.max_epochs=8, data.train_size=2000, data.val_size=100, model.optimizer.lr=1e-3]
  prg: [trainer.max_epochs=12, data.train_size=2000, data.val_size=200, model.optimizer.lr=1e-3]
