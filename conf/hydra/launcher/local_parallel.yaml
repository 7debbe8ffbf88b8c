# Parallel local jobs for -m sweeps (hydra-joblib-launcher; pip install -e ".[launchers]"):
#   mvgnn-eval -m experiment=table3 hydra/launcher=local_parallel
# Each job is one process with one torch thread (the apps' torch_threads: 1), so n_jobs
# processes use n_jobs cores: 2 x 2 threads would oversubscribe a 2-core machine.
defaults:
  - joblib

n_jobs: 2
