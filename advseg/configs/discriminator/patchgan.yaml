# PatchGAN: one logit per patch of the last feature map (receptive field 31 px with 4 blocks),
# the loss averaged over patches; judges local texture, any input size.
defaults:
  - dcgan
  - _self_

head: patch
