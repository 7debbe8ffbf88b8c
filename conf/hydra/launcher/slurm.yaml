# Sweeps on a Slurm cluster (hydra-submitit-launcher; pip install -e ".[launchers]"): one
# job per sweep point, one device per job (Lightning's own Hydra multirun support was removed
# upstream because it hung; a job that wants several GPUs sets trainer=ddp and
# hydra.launcher.tasks_per_node = trainer.devices, one task per device).
#   mvgnn-train -m hydra/launcher=slurm trainer=gpu model=mmg,crg,prg hydra.launcher.partition=gpu
defaults:
  - submitit_slurm

timeout_min: 240
nodes: 1
tasks_per_node: 1
gpus_per_node: 1
cpus_per_task: 8
mem_gb: 32
