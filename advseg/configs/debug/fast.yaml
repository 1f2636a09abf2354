# @package _global_
defaults:
  - override /logger: none

# One batch per epoch, one epoch per phase: exercises both phases in seconds.
phases:
  supervised_epochs: 1
  adversarial_epochs: 1
trainer:
  limit_train_batches: 1
  limit_val_batches: 1
  enable_progress_bar: false
