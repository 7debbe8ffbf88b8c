# Several processes through Lightning's DDP; on CPU the gloo backend (devices = processes).
defaults:
  - default
strategy: ddp
accelerator: auto
devices: 2
sync_batchnorm: false
