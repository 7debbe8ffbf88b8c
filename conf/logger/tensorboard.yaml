# TensorBoard event files (tensorboard --logdir <run dir>/tensorboard) and the CSV log (from
# which training_curves.png is drawn; csv.yaml). Needs the tensorboard or tensorboardX package:
# pip install "mvgnn[tensorboard]".
defaults:
  - csv
  - _self_

tensorboard:
  _target_: lightning.pytorch.loggers.TensorBoardLogger
  save_dir: ${paths.output_dir}
  name: tensorboard
  default_hp_metric: false
