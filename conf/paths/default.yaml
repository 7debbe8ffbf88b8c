# Where a run writes: Hydra's run directory (outputs/<task>/<date>/<time>, or a multirun job's).
output_dir: ${hydra:runtime.output_dir}
