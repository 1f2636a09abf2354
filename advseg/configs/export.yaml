# python scripts/export.py ckpt_path=RUN/checkpoints/best.ckpt format=onnx|openvino|torchscript paths.output_dir=OUT
# The generator alone + OUT/model.json (input size, normalisation, threshold, spacing, commit, the check
# against the checkpoint). Use it with model=OUT/model.json in eval.py, predict.py and monitor.py.
defaults:
  - _self_
  - paths: default
  - override hydra/job_logging: stdout

task_name: export
ckpt_path: ???
format: onnx       # onnx | openvino | torchscript
fp16: false        # openvino: weights compressed to fp16
int8: false        # onnx: static int8 quantisation, calibrated on simulated and composite frames (checked on the masks)
n_check: 4         # simulated frames on which the export must agree with the checkpoint

hydra:
  run:
    dir: ${paths.output_dir}
  output_subdir: null
  job:
    chdir: false
