"""Loss zoo: BCE, focal, Dice, contextual (cosine-VGG19 and CX) and adversarial terms."""

from .adversarial import discriminator_loss, generator_adversarial_loss
from .composite import SegmentationLoss
from .contextual import ContextualLoss, VGGFeatures, cosine_contextual, cx_loss

__all__ = ["discriminator_loss", "generator_adversarial_loss", "SegmentationLoss", "ContextualLoss", "VGGFeatures",
           "cosine_contextual", "cx_loss"]
