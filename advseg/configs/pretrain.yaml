# python scripts/pretrain.py data.root=DIR [generator=unet generator.encoder=resnet18] paths.output_dir=OUT
# Masked-image pretraining on unlabelled, needle-free B-mode frames (DIR/*.png or DIR/images/*.png);
# train from the result with generator.init=OUT/pretrain.ckpt (same generator settings).
defaults:
  - _self_
  - paths: default
  - generator: unet
  - override hydra/job_logging: stdout

task_name: pretrain
seed: 0
overwrite: false
data:
  root: ???
  image_size: [128, 128]
  multiple: 32
  batch_size: 16
  crop: auto          # pretrain on the imaging field of screen captures
mask:
  patch: 8            # hidden square patches (px, at image_size)
  ratio: 0.5          # share of patches hidden
epochs: 20
lr: 1.0e-3
weight_decay: 1.0e-4
trainer:
  accelerator: auto
  enable_progress_bar: false

hydra:
  run:
    dir: ${paths.output_dir}
  output_subdir: null
  job:
    chdir: false
