# Domain randomisation for sim-to-real transfer (augment=domain): the screen-capture look, scanner
# settings (gain, TGC, gamma, dynamic range), speckle size, resolution and ultrasound artefacts
# (usaugment). Applied on the fly to float images in [0, 1]; masks move with ScreenCapture only.
transforms:
  - {name: HorizontalFlip, p: 0.5}
  - {name: ScreenCapture, scale: [0.6, 0.95], margin_grey: [0.0, 0.3], p: 0.25}
  - {name: RandomBrightnessContrast, brightness_limit: 0.2, contrast_limit: 0.25, p: 0.6}
  - {name: TimeGainCompensation, gain_db: 6.0, n_knots: 5, dynamic_range_db: 60.0, p: 0.5}
  - {name: DynamicRange, ratio: [0.7, 1.4], p: 0.5}
  - {name: RandomGamma, gamma_limit: [70, 150], p: 0.4}
  - {name: SpeckleSize, sigma_axial: [0.3, 1.2], sigma_lateral: [0.3, 2.0], p: 0.4}
  - {name: Downscale, scale_range: [0.5, 0.9], p: 0.2}
  - {name: usaugment.DepthAttenuation, attenuation_rate: [0.0, 2.0], max_attenuation: 0.0, p: 0.3}
  - {name: usaugment.GaussianShadow, strength: [0.25, 0.7], sigma_x: [0.01, 0.2], sigma_y: [0.01, 0.2], p: 0.3}
  - {name: usaugment.HazeArtifact, p: 0.2}
  - {name: usaugment.SpeckleReduction, sigma_spatial: [0.1, 2.0], sigma_color: [0.05, 1.0], p: 0.2}  # sigma_color 0 gives NaN
  - {name: GaussNoise, std_range: [0.01, 0.05], p: 0.3}
