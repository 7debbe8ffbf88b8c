run:
  dir: outputs/${task_name}/${now:%Y-%m-%d}/${now:%H-%M-%S}
sweep:
  dir: multirun/${task_name}/${now:%Y-%m-%d}/${now:%H-%M-%S}
  # A sweep's job folder: its number, then its overrides (hydra.job.override_dirname), e.g.
  # 0_data=shelf,pipeline=epi_tri. The number keeps two jobs apart whose overrides differ
  # only in an excluded key; mvgnn-collect-sweep reads a job's overrides from its
  # .hydra/overrides.yaml, not from the folder name.
  subdir: ${hydra.job.num}_${hydra.job.override_dirname}
job:
  chdir: false
  config:
    override_dirname:
      # Left out of the folder names: files and folders (a path would nest folders, and a
      # long one passes the 255-byte limit of a name) and per-stage override lists.
      exclude_keys:
        - paths.output_dir
        - ckpt_path
        - checkpoints
        - mmg_checkpoint
        - refiner_checkpoint
        - prg_checkpoint
        - estimator.checkpoint
        - model.initial_estimator.checkpoint
        - volumetric_detector
        - rig
        - detections
        - data_root
        - data.root
        - data.rig
        - data.pose_bank
        - data.noise
        - stage_overrides
        - train_overrides
