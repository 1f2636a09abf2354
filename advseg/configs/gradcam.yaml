# python scripts/gradcam.py ckpts=[RUN1/checkpoints/best_supervised.ckpt,RUN2/checkpoints/best.ckpt] data.root=DIR
defaults:
  - _self_
  - paths: default
  - override hydra/job_logging: stdout

task_name: gradcam
ckpts: ???          # rows of the grid (the paper: phase 1, fine-tuned without Adv, fine-tuned with Adv)
labels: null        # row labels; default: run folder / checkpoint (generator)
data:
  root: ???
frames: null        # frame ids (columns); default: n_frames frames with a needle
n_frames: 4
frame_stride: 5
target_layer: null  # dotted module name; default: the generator's last decoder block
threshold: null     # null: the run's validation threshold
device: cpu

hydra:
  run:
    dir: ${paths.output_dir}
  output_subdir: null   # the run folder keeps its own config.yaml; nothing of Hydra's is written into it
  job:
    chdir: false
