"""The loss zoo and its weighted sum, built from ``loss.terms.<name>.{weight, ...}``.

Supervised terms: ``bce`` (the paper's CE for one output channel), ``focal``, ``dice`` (smp's
binary losses on logits) and ``contextual``. ``adversarial`` is the generator's term of Eq. (5);
it needs the discriminator, so the trainer adds it in phase 2 with its weight ``lambda_adv``.
Terms with weight 0 are not built (no VGG19 is loaded when the contextual weight is 0).
"""

from __future__ import annotations

from typing import Any, Mapping

import torch
import torch.nn as nn
from segmentation_models_pytorch.losses import DiceLoss, FocalLoss

from .contextual import ContextualLoss

SUPERVISED = ("bce", "focal", "dice", "contextual")
TERMS = SUPERVISED + ("adversarial",)


def _bce(**kw: Any) -> nn.Module:
    return nn.BCEWithLogitsLoss(**kw)


def _focal(alpha: float = 0.75, gamma: float = 2.0) -> nn.Module:
    return FocalLoss(mode="binary", alpha=alpha, gamma=gamma)


def _dice(smooth: float = 0.0, eps: float = 1e-7) -> nn.Module:
    return DiceLoss(mode="binary", from_logits=True, smooth=smooth, eps=eps)


BUILDERS = {"bce": _bce, "focal": _focal, "dice": _dice, "contextual": ContextualLoss}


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
