# TensorBoard event files (tensorboard --logdir <run dir>/tensorboard) and the CSV log (from
# which training_curves.png is drawn). Needs the tensorboard or tensorboardX package:
# pip install "mvgnn[tensorboard]".
csv:
  _target_: lightning.pytorch.loggers.CSVLogger
  save_dir: ${paths.output_dir}
  name: csv
tensorboard:
  _target_: lightning.pytorch.loggers.TensorBoardLogger
  save_dir: ${paths.output_dir}
  name: tensorboard
  default_hp_metric: false
