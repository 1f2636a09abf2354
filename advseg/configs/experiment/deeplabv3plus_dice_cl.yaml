# @package _global_
# Paper Table I: DeepLabV3+ with Dice + CL (phase 1 only)
defaults:
  - _paper_base
  - override /generator: deeplabv3plus
  - override /loss: dice_cl

run_name: deeplabv3plus_dice_cl
phases:
  adversarial_epochs: 0
