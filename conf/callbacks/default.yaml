model_checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: "epoch_{epoch:03d}"
  monitor: val/loss
  mode: min
  save_last: true
  save_top_k: 1
  auto_insert_metric_name: false
random_state:          # the global random states in each checkpoint: a resumed run draws as if never stopped
  _target_: mvgnn.callbacks.RandomStateCheckpoint
