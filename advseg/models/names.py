"""Generator architecture names, without torch or smp (the light config check uses them before any heavy import)."""

from __future__ import annotations

# Names accepted besides smp's own architecture names (case-insensitive; '-' and '_' ignored).
ALIASES = {"unet": "unet", "unetplusplus": "unetplusplus", "unet++": "unetplusplus", "deeplabv3plus": "deeplabv3plus",
           "deeplabv3+": "deeplabv3plus", "attentionunet": "attention_unet"}

# Architectures whose decoder has one block per encoder stage (generator.decoder_channels: one width each).
STAGED_DECODERS = ("unet", "unetplusplus", "attention_unet")


def canonical_arch(arch: str) -> str:
    """The one spelling of ``arch``: ``UNet++`` and ``unet_plusplus`` are ``unetplusplus``, ``Attention-UNet`` is
    ``attention_unet``; other names are smp's, lower-cased."""
    key = arch.lower().replace("-", "").replace("_", "")
    return ALIASES.get(key, key)
