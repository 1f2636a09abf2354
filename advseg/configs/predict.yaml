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
# Frames segmented at once (rows, monitor and overlays stay in frame order): an OpenVINO export runs them as
# asynchronous requests from one thread, the checkpoint and ONNX Runtime in threads. On 2 cores 3 ran faster than 1
# and 2 in the frame loop (benchmarks/predict.md)
workers: 3
overwrite: false

hydra:
  run:
    dir: ${paths.output_dir}
  output_subdir: null
  job:
    chdir: false
