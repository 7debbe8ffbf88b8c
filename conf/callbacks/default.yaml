model_checkpoint:      # the best epoch by val/loss
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: "epoch_{epoch:03d}"
  monitor: val/loss
  mode: min
  save_last: false     # Lightning 2.6 writes last.ckpt only with a new best: latest does it
  save_top_k: 1
  auto_insert_metric_name: false
latest:                # last.ckpt after every epoch, whether it was the best or not: resume from it
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: last
  monitor: null
  save_top_k: 1
  enable_version_counter: false   # a resumed run overwrites last.ckpt, not last-v1.ckpt
random_state:          # the global random states in each checkpoint: a resumed run draws as if never stopped
  _target_: mvgnn.callbacks.RandomStateCheckpoint
progress:              # Lightning's progress bar on a terminal; else (a log file, a pipe) a log line every 10 %
  _target_: mvgnn.callbacks.training_progress
  enabled: ${oc.select:trainer.enable_progress_bar,true}   # trainer.enable_progress_bar=false: none
  every: 10            # percent of the fit between two log lines
