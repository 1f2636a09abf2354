# Extra Lightning callbacks, each a `_target_` node: callbacks=[early_stopping,lr_monitor,rich_progress_bar],
# or your own: +callbacks.mine._target_=my_pkg.MyCallback. best/last/phase checkpoints are always written.
