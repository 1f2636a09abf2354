"""Generators (smp architectures and an attention-gated U-Net) and the DCGAN discriminator."""

from .discriminator import Discriminator
from .generators import (
           AttentionUnet,
           available_architectures,
           build_generator,
           check_input_size,
           input_multiple,
)

__all__ = ["Discriminator", "AttentionUnet", "available_architectures", "build_generator", "check_input_size",
           "input_multiple"]
