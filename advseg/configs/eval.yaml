# python scripts/eval.py ckpt_path=RUN/checkpoints/best.ckpt data.root=DIR paths.output_dir=OUT
# python scripts/eval.py predictions_dir=PRED data.root=DIR     (masks from another tool, same file names)
defaults:
  - _self_
  - segmenter: default   # ckpt_path | model, device, threshold, crop, tta, adapt
  - paths: default
  - needle: default
  - override hydra/job_logging: stdout

task_name: eval
predictions_dir: null
data:
  root: ???
  split: all          # all | train | val | test (test/val need a splits file); all on the model's own
                      # training folder is refused unless allow_train_frames=true
  splits_file: null   # default: splits.json of the checkpoint's run folder
allow_train_frames: false
n_overlays: 8         # image | truth | prediction PNGs with the fitted needles
continuity_threshold: 0.7

hydra:
  run:
    dir: ${paths.output_dir}
  output_subdir: null   # the run folder keeps its own config.yaml; nothing of Hydra's is written into it
  job:
    chdir: false
