# python scripts/simulate.py out=DIR n_sweeps=N frames_per_sweep=F image_size=[H,W] seed=S mode=insertion|transverse|both
defaults:
  - paths: default
  - sim: default
  - _self_
  - override hydra/job_logging: stdout

task_name: simulate
out: ${paths.output_dir}
n_sweeps: 8
frames_per_sweep: 20
image_size: [657, 671]   # rows x cols (the paper's); pixel spacing scales to keep 50 x 51.3 mm
seed: 0
mode: insertion          # insertion | transverse | both
composite_fraction: 0.0  # share of sweeps that are composites on real needle-free frames (sim.background.*)
name: advseg-sim
overwrite: false
check: true              # run the dataset checker and print its summary afterwards

hydra:
  run:
    dir: ${out}
  output_subdir: null
  job:
    chdir: false
