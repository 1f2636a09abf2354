# python scripts/eval.py ckpt_path=RUN/checkpoints/best.ckpt data.root=DIR paths.output_dir=OUT
# python scripts/eval.py predictions_dir=PRED data.root=DIR     (masks from another tool, same file names)
defaults:
  - _self_
  - paths: default
  - needle: default
  - override hydra/job_logging: stdout

task_name: eval
ckpt_path: null
model: null          # an export (scripts/export.py: EXPORT/model.json) instead of a checkpoint
trust_torchscript: false  # a TorchScript export (model=) runs code when loaded: true only for one you trust
predictions_dir: null
data:
  root: ???
  split: all          # all | train | val | test (test/val need a splits file); all on the model's own
                      # training folder is refused unless allow_train_frames=true
  splits_file: null   # default: splits.json of the checkpoint's run folder
allow_train_frames: false
threshold: null       # null: the run's validation threshold
device: cpu
crop: null            # null: the run's data.crop; auto: segment only the imaging field of screen captures
tta: none             # flip: average the probabilities of each frame and its mirror image (2 passes)
adapt: none             # bn: batch-norm statistics re-estimated on the data's own frames (a checkpoint only)
adapt_frames: 64        # frames spread over the data for adapt=bn
n_overlays: 8         # image | truth | prediction PNGs with the fitted needles
continuity_threshold: 0.7

hydra:
  run:
    dir: ${paths.output_dir}
  output_subdir: null   # the run folder keeps its own config.yaml; nothing of Hydra's is written into it
  job:
    chdir: false
