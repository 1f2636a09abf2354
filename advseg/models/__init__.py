"""Generators (smp architectures and an attention-gated U-Net) and the DCGAN discriminator.

Exports load on first use: :mod:`advseg.models.names` (architecture spellings) needs neither torch nor smp,
and the light config check imports it before any heavy import."""

from ..lazy import lazy_exports

_EXPORTS = {
    "Discriminator": ".discriminator", "AttentionUnet": ".generators", "available_architectures": ".generators",
    "build_generator": ".generators", "check_input_size": ".generators", "input_multiple": ".generators",
    "canonical_arch": ".names",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
