# Built-in simulated data (the default everywhere). The folder is simulated when missing.
source: sim              # simulated into root when missing; data=folder never simulates
root: ${paths.data_dir}/sim-${data.simulate.mode}-${data.simulate.n_sweeps}x${data.simulate.frames_per_sweep}-${data.simulate.image_size[0]}x${data.simulate.image_size[1]}-composite${data.simulate.composite_fraction}-seed${data.simulate.seed}
test_root: null
image_size: [256, 256]   # network input (rows, cols), aspect ratio kept, then padded to `multiple`
multiple: 32
batch_size: 8
epoch_samples: null      # training frames per epoch (null: all); an int draws the next N of a shuffled stream
mix: []                  # more training folders, each a share of every epoch: [{root: DIR, share: 0.25}] (README "Real needles")
unlabelled: null         # unlabelled target frames (PNG folder): phase 2 adapts to them in output space (README "Real needles")
num_workers: 0
val_fraction: 0.2        # of sweeps, not frames (the paper's 8:2)
test_fraction: 0.0
n_folds: null            # k-fold over sweeps: set n_folds and fold=
fold: null
seed: ${seed}
normalisation: minmax    # per-image min-max (the paper's); unit, zscore, or clahe (min-max, then CLAHE at the input size)
crop: none               # auto: train and infer on the imaging field found inside screen captures
splits_file: null        # re-run from a saved splits.json
splits_out: ${paths.output_dir}/splits.json
simulate:
  n_sweeps: 16
  frames_per_sweep: 20
  image_size: [657, 671]
  seed: 0
  mode: insertion
  composite_fraction: 0.0  # share of sweeps that are composites: simulated needles on real tissue (sim.background)
