# One-cycle per phase, stepped per batch (max_lr defaults to the optimizer's lr, total_steps to the phase's batches).
supervised: {_target_: torch.optim.lr_scheduler.OneCycleLR, pct_start: 0.3}
generator: {_target_: torch.optim.lr_scheduler.OneCycleLR, pct_start: 0.3}
discriminator: {_target_: torch.optim.lr_scheduler.OneCycleLR, pct_start: 0.3}
