# Arguments of lightning.pytorch.Trainer. max_epochs: null = phases.supervised_epochs + phases.adversarial_epochs.
accelerator: auto
devices: 1
strategy: auto
num_nodes: 1
precision: 32-true
max_epochs: null
deterministic: false
log_every_n_steps: 5
num_sanity_val_steps: 0
enable_progress_bar: true
check_val_every_n_epoch: 1
limit_train_batches: null
limit_val_batches: null
fast_dev_run: false
benchmark: false
