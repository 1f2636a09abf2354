# make demo = python scripts/demo.py paths.output_dir=outputs/quickstart
# Trains the quickstart (any training override works), then scores the best checkpoint on
# sweeps it never saw (another seed; composites on the library's held-out backgrounds) and prints a
# summary. A finished run is re-scored.
defaults:
  - train
  - _self_
  - override experiment: quickstart

task_name: demo
heldout:
  n_sweeps: 8            # mode=both with half composites: 4 composite, 2 insertion, 2 transverse sweeps
  frames_per_sweep: 16
  seed: 1000             # the training data use seed 0: other scenes, other tissue
  n_overlays: 4
