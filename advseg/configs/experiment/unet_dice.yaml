# @package _global_
# Paper Table I: U-Net with Dice (phase 1 only)
defaults:
  - _paper_base
  - override /generator: unet
  - override /loss: dice

run_name: unet_dice
phases:
  adversarial_epochs: 0
