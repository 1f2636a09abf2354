# Stops the whole fit (both phases) when the monitored metric stops improving.
early_stopping:
  _target_: lightning.pytorch.callbacks.EarlyStopping
  monitor: ${monitor}
  mode: ${monitor_mode}
  patience: 5
  check_on_train_epoch_end: true
