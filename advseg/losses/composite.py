"""The loss zoo and its weighted sum, built from ``loss.terms.<name>.{weight, ...}``.

Supervised terms: ``bce`` (the paper's CE for one output channel), ``focal`` (smp's binary focal
loss on logits), ``dice`` (Eq. 1 per image, :class:`DiceLoss`) and ``contextual``. ``adversarial`` is the generator's term of Eq. (5);
it needs the discriminator, so the trainer adds it in phase 2 with its weight ``lambda_adv``.
Terms with weight 0 are not built (no VGG19 is loaded when the contextual weight is 0).
"""

from __future__ import annotations

from typing import Any, Mapping

import torch
import torch.nn as nn
from segmentation_models_pytorch.losses import FocalLoss

from .contextual import ContextualLoss

SUPERVISED = ("bce", "focal", "dice", "contextual")
TERMS = SUPERVISED + ("adversarial",)


def _bce(**kw: Any) -> nn.Module:
    return nn.BCEWithLogitsLoss(**kw)


def _focal(alpha: float = 0.75, gamma: float = 2.0) -> nn.Module:
    return FocalLoss(mode="binary", alpha=alpha, gamma=gamma)


DICE_REDUCTIONS = ("mean", "sum", "none", "batch")


class DiceLoss(nn.Module):
    """Eq. (1) on soft predictions, per image: ``1 - (2|P.Y| + s) / (|P| + |Y| + s)``.

    ``reduction``: ``mean`` / ``sum`` over the images of the batch, ``none`` (one value per image),
    or ``batch`` (the sums pooled over the whole batch, like smp's binary DiceLoss). ``smooth`` (s,
    in pixels) gives a needle-free image the loss ``|P| / (|P| + s)``, so its false positives are
    penalised; with s = 0 such an image has a constant loss of 1 and no gradient. On a needle of
    a few hundred pixels s = 1 changes the value by well under 1 %.
    """

    def __init__(self, reduction: str = "mean", smooth: float = 1.0, eps: float = 1e-7):
        super().__init__()
        if reduction not in DICE_REDUCTIONS:
            raise ValueError(f"reduction must be one of {DICE_REDUCTIONS}, got {reduction!r}")
        if float(smooth) < 0:
            raise ValueError(f"smooth must be >= 0, got {smooth}")
        self.reduction, self.smooth, self.eps = reduction, float(smooth), float(eps)

    def forward(self, logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        p, y = torch.sigmoid(logits).flatten(1), target.flatten(1).to(logits.dtype)
        inter, total = (p * y).sum(1), p.sum(1) + y.sum(1)
        if self.reduction == "batch":
            inter, total = inter.sum(), total.sum()
        dice = (2 * inter + self.smooth) / (total + self.smooth).clamp_min(self.eps)
        loss = 1 - dice
        if self.reduction == "mean":
            return loss.mean()
        return loss.sum() if self.reduction == "sum" else loss


BUILDERS = {"bce": _bce, "focal": _focal, "dice": DiceLoss, "contextual": ContextualLoss}


class SegmentationLoss(nn.Module):
    """Weighted sum of supervised terms; ``forward`` returns the total and each term's value."""

    def __init__(self, terms: Mapping[str, Mapping[str, Any]]):
        super().__init__()
        unknown = sorted(set(terms) - set(TERMS))
        if unknown:
            raise ValueError(f"loss.terms: unknown term(s) {unknown}; known: {list(TERMS)}")
        self.weights: dict[str, float] = {}
        self.terms = nn.ModuleDict()
        for name in SUPERVISED:
            spec = dict(terms.get(name) or {})
            w = float(spec.pop("weight", 0.0))
            if w == 0.0:
                continue
            if spec.get("reduction") == "none":
                raise ValueError(f"loss.terms.{name}.reduction=none gives one value per image; "
                                 f"training needs mean, sum or batch")
            try:
                self.terms[name] = BUILDERS[name](**spec)
            except TypeError as e:
                raise ValueError(f"loss.terms.{name}: bad parameters {spec}: {e}") from None
            self.weights[name] = w
        self.adversarial_weight = float((terms.get("adversarial") or {}).get("weight", 0.0))
        if not self.weights:
            raise ValueError("loss.terms: every supervised term has weight 0; give at least one a weight")

    def forward(self, logits: torch.Tensor, target: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        parts = {name: term(logits, target) for name, term in self.terms.items()}
        total = sum(self.weights[n] * v for n, v in parts.items())
        return total, parts

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {"weights": dict(self.weights), "adversarial_weight": self.adversarial_weight}
        if "contextual" in self.terms:
            out["contextual_vgg_weights"] = self.terms["contextual"].weights_source
        return out
