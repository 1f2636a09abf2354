# @package _global_
# Paper Table I: AdvSeg-Net(2): UNet++ generator, Dice + CL, then + Adv (the final model)
defaults:
  - _paper_base
  - override /generator: unetplusplus
  - override /loss: dice_cl_adv

run_name: advsegnet2
phases:
  adversarial_epochs: 40
