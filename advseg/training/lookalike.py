"""The auxiliary look-alike output (``loss.lookalike``): a second head on the generator's decoder.

Real needle-free tissue holds bright straight lines (fascia, aponeuroses) that the needle head
learns to call needles. Where a frame's look-alike mask is known (``lookalikes/<id>.png``, e.g. the
aponeurosis masks of a composite's real background), a second head on the same decoder features is
trained to mark them, so those features must tell the two apart. The head is a fresh copy of the
generator's own segmentation head; it lives beside the generator, not in it, so inference,
export and checkpoints loaded by :class:`advseg.inference.Segmenter` are unchanged.
"""

from __future__ import annotations

import copy

import torch
import torch.nn as nn

from ..losses.composite import DiceLoss


class LookalikeHead(nn.Module):
    """Second output on ``generator``'s decoder features: BCE + batch-pooled Dice on known frames only."""

    def __init__(self, generator: nn.Module, weight: float):
        super().__init__()
        head = getattr(generator, "segmentation_head", None)
        if not isinstance(head, nn.Module):
            raise ValueError(f"loss.lookalike.weight={weight:g}: the generator {type(generator).__name__} has no "
                             "segmentation_head to copy; use an smp architecture or loss.lookalike.weight=0")
        self.weight = float(weight)
        self.head = copy.deepcopy(head)
        for m in self.head.modules():
            if hasattr(m, "reset_parameters"):
                m.reset_parameters()
        self.bce, self.dice = nn.BCEWithLogitsLoss(), DiceLoss(reduction="batch")
        self._features: torch.Tensor | None = None
        # A pre-hook on the generator's own head: its input is the decoder output of the last forward.
        head.register_forward_pre_hook(self._capture)

    def _capture(self, module: nn.Module, args: tuple) -> None:
        self._features = args[0] if self.training else None

    def loss(self, batch: dict) -> torch.Tensor:
        """The look-alike loss of the generator's last forward on ``batch`` (0 with no known frame)."""
        feats, self._features = self._features, None
        if feats is None:
            raise RuntimeError("LookalikeHead.loss: no decoder features captured; call the generator in training "
                               "mode on the batch first")
        known = batch["lookalike_known"].to(feats.device) > 0.5
        if not known.any():
            return feats.sum() * 0.0  # keeps the graph, gives nothing a gradient
        logits = self.head(feats[known])
        target = batch["lookalike"].to(logits.device)[known].to(logits.dtype)
        return self.bce(logits, target) + self.dice(logits, target)

    @torch.no_grad()
    def predict(self, generator: nn.Module, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Needle and look-alike probabilities of the batch ``x``, both heads on the same decoder features."""
        feats: dict[str, torch.Tensor] = {}
        handle = generator.segmentation_head.register_forward_pre_hook(lambda m, a: feats.__setitem__("f", a[0]))
        try:
            needle = torch.sigmoid(generator(x))
        finally:
            handle.remove()
        return needle, torch.sigmoid(self.head(feats["f"]))
