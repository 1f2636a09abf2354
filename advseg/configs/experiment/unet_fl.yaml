# @package _global_
# Paper Table I: U-Net with FL (phase 1 only)
defaults:
  - _paper_base
  - override /generator: unet
  - override /loss: focal

run_name: unet_fl
phases:
  adversarial_epochs: 0
