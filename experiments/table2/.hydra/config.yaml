task_name: reposition
seed: 0
ckpt_path: null
device: cpu
grid:
  theta_deg:
  - 5
  - 10
  - 15
  dp_mm:
  - 0
  - 3
  - 6
  trials: 5
trial:
  image_size:
  - 256
  - 256
  insertion_angle_deg:
  - 15.0
  - 40.0
  monitor_frames: 8
  success_fraction: 0.3
  footprint_half_mm: 25.65
search:
  turn_deg: 90.0
  range_mm: 20.0
  step_mm: 0.5
  speed_mm_s: 10.0
  correction: centre
  dbscan_eps_mm: 1.5
  dbscan_min_samples: 3
  ransac_residual_mm: 0.6
  ransac_max_trials: 1000
  min_points: 5
noise:
  tracking_mm: 0.1
  tracking_deg: 0.1
  calibration_mm: 0.2
  calibration_deg: 0.2
  latency_ms: 10.0
  segmentation_jitter_mm: 0.2
  outlier_rate: 0.05
  dropout_rate: 0.05
  deformation_per_mm: 0.03
sensitivity:
  enabled: true
  scales:
  - 0
  - 1
  - 2
  - 4
paths:
  root_dir: ${oc.env:ADVSEG_ROOT,.}
  data_dir: ${paths.root_dir}/data
  output_dir: experiments/table2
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
