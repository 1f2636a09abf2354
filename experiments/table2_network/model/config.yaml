task_name: demo
run_name: quickstart
seed: 42
ckpt_path: null
init_ckpt: null
monitor: val/iou
monitor_mode: max
checkpoint:
  select: last_phase
  best_weights_only: true
phases:
  supervised_epochs: 12
  adversarial_epochs: 3
  g_steps: 1
  d_steps: 1
optim:
  supervised:
    _target_: torch.optim.Adam
    lr: 0.001
    betas:
    - 0.5
    - 0.999
    weight_decay: 0.0
  generator:
    _target_: torch.optim.Adam
    lr: 0.0002
    betas:
    - 0.5
    - 0.999
    weight_decay: 0.0
  discriminator:
    _target_: torch.optim.Adam
    lr: 0.0001
    betas:
    - 0.5
    - 0.999
    weight_decay: 0.0
  grad_clip: 0.0
val:
  threshold: 0.5
  loss: null
  n_overlays: 4
paths:
  root_dir: .
  data_dir: ./data
  output_dir: /work/main/outputs/qs_cos
sim:
  probe:
    width_mm: 51.3
    depth_mm: 50.0
    lens_offset_mm: 0.0
    center_frequency_mhz: 6.7
  elevation:
    focus_depth_mm:
    - 18.0
    - 30.0
    width_at_focus_mm:
    - 0.8
    - 2.5
    width_at_skin_mm:
    - 2.5
    - 4.0
  speckle:
    decorrelation: 0.15
    electronic_noise: 0.02
  psf:
    axial_fwhm_mm:
    - 0.25
    - 0.35
    lateral_fwhm_focus_mm:
    - 0.35
    - 0.45
    lateral_fwhm_far_mm:
    - 0.5
    - 0.7
  attenuation:
    alpha_db_cm_mhz:
    - 0.4
    - 0.7
    tgc_residual_db:
    - 3.0
    - 6.0
  focal_zone:
    depth_mm:
    - 25.0
    - 32.0
    gain_db:
    - 1.0
    - 3.0
    width_mm: 8.0
  log_compression:
    dynamic_range_db:
    - 50.0
    - 80.0
    tissue_grey:
    - 30.0
    - 55.0
  tissue:
    n_layers:
    - 3
    - 6
    layer_contrast_db: 5.0
    boundary_tilt_deg: 12.0
    boundary_waviness_mm:
    - 0.0
    - 1.5
    near_field_clutter:
    - 0.0
    - 1.5
  fascia:
    count:
    - 2
    - 6
    thickness_mm:
    - 0.2
    - 0.8
    length_mm:
    - 10.0
    - 50.0
    tilt_deg_std: 10.0
    amplitude:
    - 8.0
    - 30.0
    gap_fraction:
    - 0.0
    - 0.35
    needle_parallel_fraction: 0.3
  hypoechoic:
    count:
    - 0
    - 3
    radius_mm:
    - 1.5
    - 6.0
    echogenicity:
    - 0.03
    - 0.3
    vessel_fraction: 0.5
    posterior_enhancement: 0.3
  distractors:
    count:
    - 0
    - 2
    length_mm:
    - 5.0
    - 15.0
    diameter_mm:
    - 0.3
    - 0.8
    amplitude:
    - 10.0
    - 30.0
  needle:
    gauge:
    - 18
    - 22
    insertion_angle_deg:
    - 10.0
    - 50.0
    shaft_amplitude:
    - 30.0
    - 80.0
    shaft_min_fraction:
    - 0.15
    - 0.45
    shaft_beta0_deg:
    - 5.0
    - 10.0
    tip_amplitude:
    - 20.0
    - 50.0
    reverb_ratio:
    - 0.3
    - 0.6
    reverb_count: 4
    shadow_factor:
    - 0.3
    - 0.7
    entry_margin_mm:
    - 0.0
    - 10.0
    max_tip_depth_mm:
    - 25.0
    - 45.0
    entry_depth_mm: 0.0
  insertion:
    no_needle_fraction: 0.1
    pre_entry_frames:
    - 0.0
    - 0.15
    misaligned_fraction: 0.4
    misalign_deg:
    - 0.0
    - 15.0
    offset_mm:
    - 0.0
    - 3.0
    drift_fraction: 0.3
  transverse:
    angle_deg:
    - 75.0
    - 105.0
    range_mm:
    - 20.0
    - 40.0
  background:
    root: null
    sources:
    - timtrack_cc0
    - usgra_ccby
    - dltrack_apache
    split: train
    crop: auto
    min_size: 64
    dynamic_range_db:
    - 50.0
    - 80.0
    field_depth_mm:
    - 25.0
    - 60.0
    window_scale:
    - 0.55
    - 1.0
    needle_angle_deg:
    - 5.0
    - 60.0
    entry_depth_fraction:
    - 0.0
    - 0.6
    needle_gain_db:
    - -10.0
    - 4.0
    out_of_plane_fraction: 0.3
    out_of_plane_deg:
    - 1.0
    - 8.0
    out_of_plane_mm:
    - 0.0
    - 1.5
    no_needle_fraction: 0.15
    hard_negative_fraction: 0.3
    transverse_fraction: 0.3
data:
  source: sim
  root: ./data/sim-both-40x16-128x128-composite0.5-seed0
  test_root: null
  image_size:
  - 128
  - 128
  multiple: 32
  batch_size: 8
  num_workers: 0
  val_fraction: 0.2
  test_fraction: 0.0
  n_folds: null
  fold: null
  seed: 42
  normalisation: minmax
  crop: none
  splits_file: null
  splits_out: /work/main/outputs/qs_cos/splits.json
  simulate:
    n_sweeps: 40
    frames_per_sweep: 16
    image_size:
    - 128
    - 128
    seed: 0
    mode: both
    composite_fraction: 0.5
augment:
  transforms:
  - name: HorizontalFlip
    p: 0.3
  - name: RandomBrightnessContrast
    brightness_limit: 0.1
    contrast_limit: 0.1
    p: 0.3
  - name: GaussNoise
    std_range:
    - 0.01
    - 0.05
    p: 0.2
  - name: GaussianBlur
    blur_limit:
    - 3
    - 5
    p: 0.2
generator:
  arch: unet
  encoder: resnet18
  encoder_weights: null
  init: null
  encoder_depth: 5
  decoder_channels: null
discriminator:
  channels:
  - 16
  - 32
  - 64
  - 128
  dropout: 0.25
  negative_slope: 0.2
  conditional: false
  head: flatten
  input_size: null
  real_label: 1.0
  real_noise: 0.0
  real_blur_px: 0.0
loss:
  terms:
    bce:
      weight: 0.0
    focal:
      weight: 0.0
      alpha: 0.75
      gamma: 2.0
    dice:
      weight: 1.0
      reduction: mean
      smooth: 1.0
    contextual:
      weight: 0.001
      variant: cosine
      layers:
      - relu2_2
      vgg_weights: null
      band_width: 0.8
    adversarial:
      weight: 0.1
trainer:
  accelerator: auto
  devices: 1
  strategy: auto
  num_nodes: 1
  precision: 32-true
  max_epochs: null
  deterministic: false
  log_every_n_steps: 5
  num_sanity_val_steps: 0
  enable_progress_bar: true
  check_val_every_n_epoch: 1
  limit_train_batches: null
  limit_val_batches: null
  fast_dev_run: false
  benchmark: false
scheduler:
  supervised:
    _target_: torch.optim.lr_scheduler.CosineAnnealingLR
    eta_min: 1.0e-05
  generator:
    _target_: torch.optim.lr_scheduler.StepLR
    step_size: 2
    gamma: 0.5
  discriminator:
    _target_: torch.optim.lr_scheduler.StepLR
    step_size: 2
    gamma: 0.5
callbacks: {}
logger:
  _target_: lightning.pytorch.loggers.TensorBoardLogger
  save_dir: /work/main/outputs/qs_cos
  name: tensorboard
  version: ''
  default_hp_metric: false
heldout:
  n_sweeps: 8
  frames_per_sweep: 16
  seed: 1000
  n_overlays: 4
