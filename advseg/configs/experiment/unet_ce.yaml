# @package _global_
# Paper Table I: U-Net with CE (phase 1 only)
defaults:
  - _paper_base
  - override /generator: unet
  - override /loss: bce

run_name: unet_ce
phases:
  adversarial_epochs: 0
