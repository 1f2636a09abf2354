"""Contextual losses on VGG19 features of masks (paper Eq. 2, and Mechrez's CX loss).

Masks are sigmoid probabilities (or the ground truth), optionally area-pooled by ``downsample``
(the VGG features cost most of a CPU training step at full size), replicated to three channels and
ImageNet-normalised. Two variants:
- ``cosine``: the paper's Eq. (2), ``1 - cos(VGG19(Y), VGG19(Y_hat))`` on flattened feature maps;
- ``cx``: Mechrez et al. 2018, which the paper's published code actually used (relu5_4, h = 0.8).

VGG19 weights never download: ``imagenet`` reads torchvision's file from the local torch hub
cache, a path reads that file, and ``None`` keeps random features (recorded as such).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import torch
import torch.nn as nn
import torch.nn.functional as F

VGG19_FILE = "vgg19-dcbb9e9d.pth"  # torchvision's ImageNet weights
IMAGENET_MEAN, IMAGENET_STD = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)


def vgg19_layer_names() -> list[str]:
    """Names of ``torchvision.models.vgg19().features`` modules: conv1_1, relu1_1, ..., pool5."""
    names, convs = [], (2, 2, 4, 4, 4)
    for block, n in enumerate(convs, start=1):
        for i in range(1, n + 1):
            names += [f"conv{block}_{i}", f"relu{block}_{i}"]
        names.append(f"pool{block}")
    return names


def default_vgg19_path() -> Path:
    return Path(torch.hub.get_dir()) / "checkpoints" / VGG19_FILE


class VGGFeatures(nn.Module):
    """Frozen VGG19 feature extractor returning the requested layers' activations."""

    def __init__(self, layers: Sequence[str] = ("relu5_4",), weights: str | None = "imagenet"):
        super().__init__()
        from torchvision.models import vgg19

        names = vgg19_layer_names()
        unknown = [l for l in layers if l not in names]
        if unknown:
            raise ValueError(f"loss.terms.contextual.layers: unknown VGG19 layer(s) {unknown}; known: {names}")
        self.layers = list(layers)
        idx = [names.index(l) for l in self.layers]
        net = vgg19(weights=None).features
        if weights is not None:
            path = default_vgg19_path() if weights == "imagenet" else Path(weights)
            if not path.is_file():
                raise FileNotFoundError(
                    f"loss.terms.contextual.vgg_weights: VGG19 weights '{path}' not found. Nothing is downloaded at "
                    f"run time: place torchvision's {VGG19_FILE} at {default_vgg19_path()} (for 'imagenet'), pass "
                    "loss.terms.contextual.vgg_weights=/path/to/vgg19.pth, or vgg_weights=null for random features."
                )
            from ..checkpoint import load_checkpoint  # refuses pickles that would run code, names the key

            state = load_checkpoint(path, "loss.terms.contextual.vgg_weights")
            feats = {k[len("features."):]: v for k, v in state.items() if k.startswith("features.")}
            net.load_state_dict(feats or state)
            self.weights_source = str(path)
        else:
            self.weights_source = "random"
        self.net = net[: max(idx) + 1]
        self.index = dict(zip(idx, self.layers))
        for p in self.net.parameters():
            p.requires_grad_(False)
        self.net.eval()
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def train(self, mode: bool = True):  # the extractor stays in eval mode
        super().train(mode)
        self.net.eval()
        return self

    def forward(self, mask: torch.Tensor) -> list[torch.Tensor]:
        x = (mask.expand(-1, 3, -1, -1) - self.mean) / self.std
        out = []
        for i, layer in enumerate(self.net):
            x = layer(x)
            if i in self.index:
                out.append(x)
        return out


def cosine_contextual(fx: torch.Tensor, fy: torch.Tensor) -> torch.Tensor:
    """Eq. (2): ``1 - cos`` of flattened feature maps, averaged over the batch."""
    return (1.0 - F.cosine_similarity(fx.flatten(1), fy.flatten(1), dim=1, eps=1e-8)).mean()


def cx_loss(fx: torch.Tensor, fy: torch.Tensor, band_width: float = 0.8, eps: float = 1e-5) -> torch.Tensor:
    """Mechrez et al.'s contextual loss ``-log CX(x, y)`` between prediction and target features.

    ``d_ij`` is the cosine distance of prediction feature i to target feature j after centring on
    the target mean; ``d~_ij = d_ij / (min_k d_ik + eps)``; ``w = exp((1 - d~) / h)``, normalised over
    j; ``CX = mean_j max_i CX_ij``.
    """
    mu = fy.mean(dim=(0, 2, 3), keepdim=True)
    x = F.normalize((fx - mu).flatten(2), dim=1)  # N, C, Px
    y = F.normalize((fy - mu).flatten(2), dim=1)  # N, C, Py
    d = 1.0 - torch.bmm(x.transpose(1, 2), y)  # N, Px, Py
    d_rel = d / (d.min(dim=2, keepdim=True).values + eps)
    w = torch.exp((1.0 - d_rel) / band_width)
    cx = w / w.sum(dim=2, keepdim=True)
    score = cx.max(dim=1).values.mean(dim=1)  # N
    return (-torch.log(score + eps)).mean()


class ContextualLoss(nn.Module):
    """Contextual loss between predicted probabilities and the ground-truth mask."""

    def __init__(
        self,
        variant: str = "cosine",
        layers: Sequence[str] = ("relu5_4",),
        vgg_weights: str | None = "imagenet",
        band_width: float = 0.8,
        features: nn.Module | None = None,
        downsample: int = 1,
    ):
        super().__init__()
        if variant not in ("cosine", "cx"):
            raise ValueError(f"loss.terms.contextual.variant must be 'cosine' or 'cx', got '{variant}'")
        if isinstance(downsample, bool) or not isinstance(downsample, int) or downsample < 1:
            raise ValueError(f"loss.terms.contextual.downsample must be an integer >= 1, got {downsample!r}")
        self.variant, self.band_width, self.downsample = variant, float(band_width), downsample
        self.features = features if features is not None else VGGFeatures(layers, vgg_weights)

    @property
    def weights_source(self) -> str:
        return getattr(self.features, "weights_source", "custom")

    def _pool(self, mask: torch.Tensor) -> torch.Tensor:
        # Area pooling keeps a thin needle as soft values; VGG's cost falls with the square of the factor.
        return F.avg_pool2d(mask, self.downsample) if self.downsample > 1 else mask

    def forward(self, logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        fx = self.features(self._pool(torch.sigmoid(logits)))
        with torch.no_grad():
            fy = self.features(self._pool(target.float()))
        if self.variant == "cosine":
            terms = [cosine_contextual(a, b) for a, b in zip(fx, fy)]
        else:
            terms = [cx_loss(a, b, self.band_width) for a, b in zip(fx, fy)]
        return torch.stack(terms).mean()
