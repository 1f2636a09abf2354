# @package _global_
# The paper's final model, AdvSeg-Net(2): UNet++/resnet34, Dice + 0.001 CL, then + 0.1 Adv,
# 512 x 512, 40 + 40 epochs. Meant for a GPU; needs VGG19 ImageNet weights in the torch hub cache
# (or loss.terms.contextual.vgg_weights=PATH|null).
defaults:
  - advsegnet2

run_name: paper
