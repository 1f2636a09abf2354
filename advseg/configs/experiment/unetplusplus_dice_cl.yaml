# @package _global_
# Paper Table I: UNet++ with Dice + CL (phase 1 only)
defaults:
  - _paper_base
  - override /generator: unetplusplus
  - override /loss: dice_cl

run_name: unetplusplus_dice_cl
phases:
  adversarial_epochs: 0
