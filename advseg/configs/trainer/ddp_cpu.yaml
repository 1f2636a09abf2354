# Two CPU processes (gloo): proves the DDP code path without a GPU.
defaults:
  - default
  - _self_
accelerator: cpu
devices: 2
strategy: ddp_spawn_find_unused_parameters_true  # phase 1 leaves the discriminator unused
