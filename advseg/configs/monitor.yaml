# python scripts/monitor.py [source=sim|folder] [folder=DIR] [ckpt_path=CKPT] [scenario.misalign_deg=12] ...
defaults:
  - _self_
  - segmenter: default   # ckpt_path | model, device, threshold, crop, tta, adapt
  - paths: default
  - sim: default
  - needle: default
  - misalignment: default
  - override hydra/job_logging: stdout

task_name: monitor
source: sim          # sim: a simulated insertion with a misalignment event; folder: frames in file-name order
folder: null         # a dataset folder (masks used unless ckpt_path is given)
scenario:
  frames: 80
  onset_frame: 50    # the probe starts to turn here
  misalign_deg: 12.0
  offset_mm: 0.0
  ramp_frames: 5
  image_size: [256, 256]
  seed: 0

hydra:
  run:
    dir: ${paths.output_dir}
  output_subdir: null   # the run folder keeps its own config.yaml; nothing of Hydra's is written into it
  job:
    chdir: false
