# python scripts/selftrain.py ckpt_path=RUN/checkpoints/best.ckpt frames=DIR paths.output_dir=OUT [rounds=2]
# Self-training on an unlabelled recording: needle-shaped predictions (advseg.needle.shape) become
# pseudo-labels, mixed into the run's own training data (data.mix) for a fine-tune; 1-2 rounds.
defaults:
  - _self_
  - paths: default
  - override hydra/job_logging: stdout

task_name: selftrain
ckpt_path: ???             # a training checkpoint; its run folder's config.yaml is the recipe each round fine-tunes
frames: ???                # unlabelled frames: a folder of PNGs, or a dataset folder (its images/; masks ignored)
pixel_spacing_mm: null     # [row_mm, col_mm]; null: the folder's dataset.json
rounds: 2
share: 0.5                 # share of every fine-tuning epoch drawn from the pseudo-labelled frames
min_pseudo: 3              # a round with fewer pseudo-labels (and always one with none) stops self-training
threshold: null            # probability threshold of the predictions; null: the checkpoint's
trust_run_config: false    # let the run's config.yaml instantiate targets outside torch.optim, Lightning, advseg
shape:                     # advseg.needle.shape.ShapeLimits: what a pseudo-label must look like
  min_length_mm: 5.0
  max_length_mm: 80.0
  max_width_mm: 2.5
  max_bend_mm: 0.5
  angle_range_deg: [3.0, 70.0]
  min_layer_angle_deg: 6.0
  layer_ring_mm: [1.5, 6.0]
  min_layer_coherence: 0.3
  min_area_px: 8
finetune:                  # merged onto the run's config.yaml for each round (Dice + BCE: see benchmarks/fewshot.md)
  phases: {supervised_epochs: 6, adversarial_epochs: 0}
  optim: {supervised: {lr: 1.0e-3}}
  loss: {terms: {bce: {weight: 1.0}}}
  data: {epoch_samples: 256}
  checkpoint: {select: supervised}
  logger: null
  trainer: {enable_progress_bar: false}

hydra:
  run:
    dir: ${paths.output_dir}
  output_subdir: null
  job:
    chdir: false
