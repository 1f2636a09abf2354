# @package _global_
# Paper Table I: AdvSeg-Net(1): DeepLabV3+ generator, Dice + CL, then + Adv
defaults:
  - _paper_base
  - override /generator: deeplabv3plus
  - override /loss: dice_cl_adv

run_name: advsegnet1
phases:
  adversarial_epochs: 40
