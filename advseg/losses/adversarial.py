"""Adversarial terms of AdvSeg-Net on discriminator logits.

Eq. (4), the discriminator: ``BCE(D(G(X)), 0) + BCE(D(Y), 1)``.
Eq. (5), the generator's adversarial term: ``BCE(D(G(X)), 1)``, weighted by ``lambda_adv`` (0.1).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def discriminator_loss(real_logits: torch.Tensor, fake_logits: torch.Tensor, real_label: float = 1.0) -> torch.Tensor:
    """Eq. (4): the discriminator should call ground truth real and predictions fake.

    ``real_label`` < 1 is one-sided label smoothing (the target for ground truth). Logits of any
    shape: per image, or per patch (averaged).
    """
    real = F.binary_cross_entropy_with_logits(real_logits, torch.full_like(real_logits, float(real_label)))
    fake = F.binary_cross_entropy_with_logits(fake_logits, torch.zeros_like(fake_logits))
    return real + fake


def generator_adversarial_loss(fake_logits: torch.Tensor) -> torch.Tensor:
    """The generator term of Eq. (5): fool the discriminator into calling predictions real."""
    return F.binary_cross_entropy_with_logits(fake_logits, torch.ones_like(fake_logits))
