# @package _global_
# The network a verb runs (advseg.inference.SegmenterOptions), the same keys in eval, predict, monitor
# and reposition: exactly one of ckpt_path and model.
ckpt_path: null           # a training checkpoint (RUN/checkpoints/best.ckpt), or
model: null               # an export (scripts/export.py: EXPORT/model.json)
trust_torchscript: false  # a TorchScript export (model=) runs code when loaded: true only for one you trust
device: cpu
threshold: null           # null: the run's validation threshold
crop: null                # null: the run's data.crop; auto: segment only the imaging field of screen captures
tta: none                 # flip: average the probabilities of each frame and its mirror image (2 passes)
adapt: none               # bn: batch-norm statistics re-estimated on the data's own frames (eval and predict)
adapt_frames: 64          # frames spread over the data for adapt=bn
