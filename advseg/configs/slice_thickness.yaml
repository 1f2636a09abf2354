# python scripts/slice_thickness.py [beam_width_mm=[1.2,2.5]] [angle_deg=30] paths.output_dir=DIR
# The paper's Fig. 4f on the simulator: SSIM of each frame against the 90-degree frame.
defaults:
  - _self_
  - paths: default
  - override hydra/job_logging: stdout

task_name: slice_thickness
beam_width_mm: [1.2, 2.5]   # elevation FWHM at the needle, one curve each
angle_deg: 30.0             # needle insertion angle
step_deg: 1.0               # probe rotation step from 0 (in plane) to 90 (transverse)

hydra:
  run:
    dir: ${paths.output_dir}
  output_subdir: null
  job:
    chdir: false
