# @package _global_
# Paper Table I: Attention-UNet with Dice + CL (phase 1 only)
defaults:
  - _paper_base
  - override /generator: attention_unet
  - override /loss: dice_cl

run_name: attention_unet_dice_cl
phases:
  adversarial_epochs: 0
