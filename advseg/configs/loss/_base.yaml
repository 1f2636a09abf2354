# Every term of the loss zoo with its parameters; presets set the weights (0 = off, not built).
terms:
  bce: {weight: 0.0}
  focal: {weight: 0.0, alpha: 0.75, gamma: 2.0}
  dice: {weight: 0.0, reduction: mean, smooth: 1.0}   # Eq. (1) per image; mean | sum | none | batch (pooled)
  contextual:
    weight: 0.0
    variant: cosine        # cosine (paper Eq. 2) | cx (Mechrez; the published code)
    layers: [relu5_4]
    vgg_weights: imagenet  # imagenet (torch hub cache) | /path/to/vgg19.pth | null (random features)
    band_width: 0.8        # cx only
    downsample: 1          # area-pool both masks by this factor before VGG19 (its cost falls with the square)
  adversarial: {weight: 0.0}   # lambda_adv of Eq. (5), used in phase 2
# A second head on the decoder marks the frames' known needle look-alikes (lookalikes/<id>.png: real
# bright tissue lines) with BCE + batch Dice, this weight times it added to the generator's loss.
lookalike: {weight: 0.0}
