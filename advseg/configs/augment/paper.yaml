# The paper's augmentation table (Section II-C), albumentations 2.0.8 class names and arguments.
transforms:
  - {name: HorizontalFlip, p: 0.3}
  - {name: RandomBrightnessContrast, brightness_limit: 0.1, contrast_limit: 0.1, p: 0.3}
  - {name: GaussNoise, std_range: [0.01, 0.05], p: 0.2}
  - {name: GaussianBlur, blur_limit: [3, 5], p: 0.2}
