# python scripts/monitor.py [source=sim|folder] [folder=DIR] [ckpt_path=CKPT] [scenario.misalign_deg=12] ...
defaults:
  - _self_
  - paths: default
  - sim: default
  - needle: default
  - misalignment: default
  - override hydra/job_logging: stdout

task_name: monitor
source: sim          # sim: a simulated insertion with a misalignment event; folder: frames in file-name order
folder: null         # a dataset folder (masks used unless ckpt_path is given)
ckpt_path: null      # segment the frames with a trained model instead of using ground-truth masks
model: null          # or with an export (scripts/export.py: EXPORT/model.json)
trust_torchscript: false  # a TorchScript export (model=) runs code when loaded: true only for one you trust
device: cpu
tta: none             # flip: average the probabilities of each frame and its mirror image (2 passes)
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
