"""DCGAN-style discriminator of AdvSeg-Net (paper Fig. 2; the published code's design).

Blocks of ``Conv2d(k3, s2, p1) -> BatchNorm (not on the first block) -> LeakyReLU(0.2) ->
Dropout2d``: strided convolutions instead of pooling. The published head flattened a
512 x 512-only feature map; here ``head='global'`` pools globally (any input size) and
``head='flatten'`` sizes its linear layer from ``input_size``. ``conditional=True`` scores
(image, mask) pairs instead of masks alone. Outputs are logits (use BCE with logits).
"""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn as nn


class Discriminator(nn.Module):
    def __init__(
        self,
        channels: Sequence[int] = (16, 32, 64, 128),
        dropout: float = 0.25,
        negative_slope: float = 0.2,
        conditional: bool = False,
        head: str = "global",
        input_size: Sequence[int] | None = None,
    ):
        super().__init__()
        if head not in ("global", "flatten"):
            raise ValueError(f"discriminator.head must be 'global' or 'flatten', got '{head}'")
        if head == "flatten" and input_size is None:
            raise ValueError("discriminator.head=flatten needs discriminator.input_size=[H,W]")
        self.conditional = bool(conditional)
        in_ch = 2 if self.conditional else 1
        layers: list[nn.Module] = []
        for i, out_ch in enumerate(channels):
            layers.append(nn.Conv2d(in_ch, out_ch, 3, stride=2, padding=1))
            if i > 0:
                layers.append(nn.BatchNorm2d(out_ch))
            layers += [nn.LeakyReLU(negative_slope, inplace=True), nn.Dropout2d(dropout)]
            in_ch = out_ch
        self.features = nn.Sequential(*layers)
        self.head_type = head
        if head == "global":
            self.pool = nn.AdaptiveAvgPool2d(1)
            n_in = in_ch
        else:
            h, w = (int(v) for v in input_size)
            for _ in channels:
                h, w = (h + 1) // 2, (w + 1) // 2
            self.pool = nn.Identity()
            n_in = in_ch * h * w
        self.input_size = tuple(input_size) if input_size is not None else None
        self.fc = nn.Linear(n_in, 1)

    def forward(self, mask: torch.Tensor, image: torch.Tensor | None = None) -> torch.Tensor:
        """Logit that ``mask`` (probabilities or a ground-truth mask) is real; shape (N,)."""
        if self.conditional:
            if image is None:
                raise ValueError("a conditional discriminator needs the B-mode image")
            x = torch.cat([image, mask], dim=1)
        else:
            x = mask
        if self.head_type == "flatten" and tuple(x.shape[-2:]) != self.input_size:
            raise ValueError(f"discriminator built for {list(self.input_size)} got {list(x.shape[-2:])}; "
                             "use discriminator.head=global for any size")
        return self.fc(torch.flatten(self.pool(self.features(x)), 1)).squeeze(1)
