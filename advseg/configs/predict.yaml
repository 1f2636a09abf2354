# python scripts/predict.py ckpt_path=RUN/checkpoints/best.ckpt|model=EXPORT/model.json src=VIDEO|DICOM|DIR format=video|dicom|folder paths.output_dir=OUT
# Streams a recording through the model, needle determination and the misalignment monitor.
defaults:
  - _self_
  - paths: default
  - needle: default
  - misalignment: default
  - override hydra/job_logging: stdout

task_name: predict
ckpt_path: null           # a training checkpoint, or
model: null               # an export (scripts/export.py: EXPORT/model.json)
trust_torchscript: false  # a TorchScript export (model=) runs code when loaded: true only for one you trust
src: ???
format: video              # dicom | video | folder (PNG frames)
pixel_spacing_mm: null     # [row_mm, col_mm]: required for video and folders (DICOM carries its own)
stride: 1
start_s: null
end_s: null
threshold: null            # null: the run's validation threshold
crop: null                 # null: the run's data.crop; auto: segment only the imaging field
tta: none                  # flip: average the probabilities of each frame and its mirror image (2 passes)
adapt: none                  # bn: batch-norm statistics re-estimated on the data's own frames (a checkpoint only)
adapt_frames: 64             # frames spread over the data for adapt=bn
device: cpu
video: true                # write overlay_<recording>.mp4
fps: 10
overwrite: false

hydra:
  run:
    dir: ${paths.output_dir}
  output_subdir: null
  job:
    chdir: false
