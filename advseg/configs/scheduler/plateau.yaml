# Reduce on plateau of the monitored validation metric (`monitor`, `monitor_mode`).
supervised: {_target_: torch.optim.lr_scheduler.ReduceLROnPlateau, mode: "${monitor_mode}", factor: 0.5, patience: 2}
generator: {_target_: torch.optim.lr_scheduler.ReduceLROnPlateau, mode: "${monitor_mode}", factor: 0.5, patience: 2}
discriminator: {_target_: torch.optim.lr_scheduler.ReduceLROnPlateau, mode: "${monitor_mode}", factor: 0.5, patience: 2}
