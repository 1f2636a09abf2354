# Cosine annealing over each phase (T_max defaults to the phase's epochs).
supervised: {_target_: torch.optim.lr_scheduler.CosineAnnealingLR, eta_min: 0.0}
generator: {_target_: torch.optim.lr_scheduler.CosineAnnealingLR, eta_min: 0.0}
discriminator: {_target_: torch.optim.lr_scheduler.CosineAnnealingLR, eta_min: 0.0}
