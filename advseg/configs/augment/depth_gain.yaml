# The paper's augmentation plus a random display gain versus depth (DepthGain, advseg.data.domain): half the frames
# get a smooth gain curve of -9..+3 dB per knot, multiplying grey levels, so a needle and the tissue around it
# are dimmed together below bright structures at other depths (benchmarks/domain.md, quickstart-d4+depthgain).
transforms:
  - {name: HorizontalFlip, p: 0.3}
  - {name: RandomBrightnessContrast, brightness_limit: 0.1, contrast_limit: 0.1, p: 0.3}
  - {name: DepthGain, gain_db: [-9.0, 3.0], n_knots: 4, p: 0.5}
  - {name: GaussNoise, std_range: [0.01, 0.05], p: 0.2}
  - {name: GaussianBlur, blur_limit: [3, 5], p: 0.2}
