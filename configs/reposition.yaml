# python scripts/reposition.py [ckpt_path=CKPT] [noise.tracking_mm=0.2] [grid.trials=5] ...
defaults:
  - _self_
  - paths: default
  - sim: default
  - override hydra/job_logging: stdout

task_name: reposition
seed: 0
ckpt_path: null       # segment the transverse frames with a model instead of ground-truth masks + noise
device: cpu
grid:                 # the paper's Table II: 3 x 3 cells, 5 trials each
  theta_deg: [5, 10, 15]
  dp_mm: [0, 3, 6]
  trials: 5
trial:
  image_size: [256, 256]
  insertion_angle_deg: [15.0, 40.0]
  monitor_frames: 8
  success_fraction: 0.3     # visible again: at least 30 % of the in-plane visible shaft length in the beam
  footprint_half_mm: 25.65
search:
  turn_deg: 90.0
  range_mm: 20.0
  step_mm: 0.5
  speed_mm_s: 10.0
  correction: centre        # centre (slice-thickness correction) | top (none)
  dbscan_eps_mm: 1.5        # about 3 x the step
  dbscan_min_samples: 3
  ransac_residual_mm: 0.6   # about the needle radius
  ransac_max_trials: 1000
  min_points: 5
noise:
  tracking_mm: 0.1          # robot tracking, per frame
  tracking_deg: 0.1
  calibration_mm: 0.2       # hand-eye calibration, per trial (it dominates: see sensitivity.md)
  calibration_deg: 0.2
  latency_ms: 10.0          # image / pose time-stamp offset
  segmentation_jitter_mm: 0.2
  outlier_rate: 0.05
  dropout_rate: 0.05
  deformation_per_mm: 0.03  # needle drag per mm of probe motion while repositioning
sensitivity:
  enabled: true
  scales: [0, 1, 2, 4]

hydra:
  run:
    dir: ${paths.output_dir}
  job:
    chdir: false
