# python scripts/reposition.py [ckpt_path=CKPT | model=EXPORT | segmentation=ground_truth] [noise.tracking_mm=0.2] [grid.trials=5] ...
defaults:
  - _self_
  - segmenter: default   # ckpt_path | model, device, threshold, crop, tta, adapt
  - paths: default
  - sim: default
  - trial: default     # advseg.robot.trial.TrialConfig
  - search: default    # advseg.robot.trial.SearchConfig
  - noise: default     # advseg.robot.trial.NoiseConfig
  - override hydra/job_logging: stdout

task_name: reposition
seed: 0
segmentation: network # network: a model segments the transverse frames (the paper's way); ground_truth: masks + noise
demo_ckpt: ${paths.root_dir}/outputs/quickstart/checkpoints/best.ckpt  # the model when neither ckpt_path nor model is given
compare_ground_truth: true   # with a model: also ground-truth masks + noise on the same trials, side by side
figures: true         # figures/trial_theta<T>_dp<P>.png: a 3-D view of the first trial of each cell
grid:                 # the paper's Table II: 3 x 3 cells, 5 trials each
  theta_deg: [5, 10, 15]
  dp_mm: [0, 3, 6]
  trials: 5
sensitivity:
  enabled: true
  scales: [0, 1, 2, 4]
calibrate:            # calibrate.enabled=true: noise levels that match the paper's Table II (calibrated/)
  enabled: false
  deformation_per_mm: [0.03, 0.05, 0.1, 0.15]
  drag_rotation_per_deg: [0.0, 0.05, 0.1]
  calibration_mm: [0.2, 0.5, 1.0]     # hand-eye calibration error, 1 sigma (noise.calibration_mm)
  calibration_deg: [0.2, 0.5, 1.0]    # (noise.calibration_deg)
  bend_mm: [0.0, 1.0]
  noise_repeats: 4    # each trial's noise drawn this often: cell means are expected values, not one draw
  target: {e_p_mm: 1.51, e_theta_deg: 1.25}   # the paper's overall errors (45 trials, ex vivo)
  min_spearman: 0.5   # both errors must grow with the misalignment size (Spearman rho over the cells)

hydra:
  run:
    dir: ${paths.output_dir}
  output_subdir: null   # the run folder keeps its own config.yaml; nothing of Hydra's is written into it
  job:
    chdir: false
