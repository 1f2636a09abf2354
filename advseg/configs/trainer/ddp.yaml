# Multi-GPU / multi-node data parallel: trainer=ddp trainer.devices=4 trainer.num_nodes=2
defaults:
  - default
  - _self_
accelerator: gpu
devices: -1
strategy: ddp_find_unused_parameters_true  # phase 1 leaves the discriminator unused
sync_batchnorm: true
