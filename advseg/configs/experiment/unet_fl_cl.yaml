# @package _global_
# Paper Table I: U-Net with FL + CL (phase 1 only)
defaults:
  - _paper_base
  - override /generator: unet
  - override /loss: focal_cl

run_name: unet_fl_cl
phases:
  adversarial_epochs: 0
