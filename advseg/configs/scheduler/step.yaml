# The paper's: phase 1 constant, phase 2 halved every 8 epochs. Any torch.optim.lr_scheduler class works.
supervised: null
generator: {_target_: torch.optim.lr_scheduler.StepLR, step_size: 8, gamma: 0.5}
discriminator: {_target_: torch.optim.lr_scheduler.StepLR, step_size: 8, gamma: 0.5}
