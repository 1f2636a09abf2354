# python scripts/predict.py ckpt_path=RUN/checkpoints/best.ckpt|model=EXPORT/model.json src=VIDEO|DICOM|DIR format=video|dicom|folder paths.output_dir=OUT
# Streams a recording through the model, needle determination and the misalignment monitor.
defaults:
  - _self_
  - segmenter: default   # ckpt_path | model, device, threshold, crop, tta, adapt
  - paths: default
  - needle: default
  - misalignment: default
  - override hydra/job_logging: stdout

task_name: predict
src: ???
format: video              # dicom | video | folder (PNG frames)
pixel_spacing_mm: null     # [row_mm, col_mm]: required for video and folders (DICOM carries its own)
stride: 1
start_s: null
end_s: null
video: true                # write overlay_<recording>.mp4
fps: 10
# Frames segmented at once, each in a thread (rows, monitor and overlays stay in frame order): 2 ran 15-31 % faster in
# the frame loop on 2 cores (benchmarks/predict.md), but with an OpenVINO export it deadlocked once in four test runs
# (cause not found), so that is refused and the default is 1
workers: 1
overwrite: false

hydra:
  run:
    dir: ${paths.output_dir}
  output_subdir: null
  job:
    chdir: false
