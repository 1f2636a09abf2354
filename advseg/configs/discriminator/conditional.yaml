# Image-conditioned: scores (B-mode image, mask) pairs with the paper's whole-mask head.
defaults:
  - dcgan
  - _self_

conditional: true
