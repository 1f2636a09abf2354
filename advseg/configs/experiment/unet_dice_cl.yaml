# @package _global_
# Paper Table I: U-Net with Dice + CL (phase 1 only)
defaults:
  - _paper_base
  - override /generator: unet
  - override /loss: dice_cl

run_name: unet_dice_cl
phases:
  adversarial_epochs: 0
