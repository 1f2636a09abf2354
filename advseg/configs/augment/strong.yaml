# Stronger domain randomisation for sim-to-real transfer: the paper's set plus gain, gamma,
# small affine motion and speckle-like multiplicative noise.
transforms:
  - {name: HorizontalFlip, p: 0.5}
  - {name: RandomBrightnessContrast, brightness_limit: 0.25, contrast_limit: 0.25, p: 0.6}
  - {name: RandomGamma, gamma_limit: [70, 150], p: 0.4}
  - {name: GaussNoise, std_range: [0.01, 0.08], p: 0.3}
  - {name: MultiplicativeNoise, multiplier: [0.8, 1.2], p: 0.3}
  - {name: GaussianBlur, blur_limit: [3, 7], p: 0.3}
  - {name: Affine, scale: [0.9, 1.1], rotate: [-10, 10], translate_percent: [-0.05, 0.05], p: 0.4}
