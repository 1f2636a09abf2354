"""DCGAN-style discriminator of AdvSeg-Net (paper Fig. 2; the published code's design).

Blocks of ``Conv2d(k3, s2, p1) -> BatchNorm (not on the first block) -> LeakyReLU(0.2) ->
Dropout2d``: strided convolutions instead of pooling. Heads:

- ``flatten`` (the paper's): a linear layer over the whole flattened feature map, sized from
  ``input_size``; one logit per image that sees the whole mask (its continuity end to end).
- ``patch`` (PatchGAN): a 1 x 1 convolution, one logit per location of the last feature map,
  each judging a patch of ``receptive_field`` pixels; the loss averages over patches.
- ``global``: the linear layer on globally average-pooled features (any input size); the same
  as averaging a patch map before the loss, so it too judges patches, not the whole needle.

``conditional=True`` scores (image, mask) pairs instead of masks alone. Outputs are logits.
"""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn as nn

HEADS = ("flatten", "patch", "global")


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
        if head not in HEADS:
            raise ValueError(f"discriminator.head must be one of {HEADS}, got '{head}'")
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
        self.n_blocks = len(channels)
        if head == "patch":
            self.pool = nn.Identity()
            self.fc = nn.Conv2d(in_ch, 1, 1)
        elif head == "global":
            self.pool = nn.AdaptiveAvgPool2d(1)
            n_in = in_ch
        else:
            h, w = (int(v) for v in input_size)
            for _ in channels:
                h, w = (h + 1) // 2, (w + 1) // 2
            self.pool = nn.Identity()
            n_in = in_ch * h * w
        self.input_size = tuple(input_size) if input_size is not None else None
        if head != "patch":
            self.fc = nn.Linear(n_in, 1)

    @property
    def receptive_field(self) -> int | list[int]:
        """Pixels one output logit sees: the whole input for ``flatten``, else the conv stack's field."""
        if self.head_type == "flatten":
            return [int(v) for v in self.input_size]
        rf, jump = 1, 1
        for _ in range(self.n_blocks):  # k3 s2 convolutions
            rf, jump = rf + 2 * jump, jump * 2
        return rf

    def describe(self) -> dict:
        return {"head": self.head_type, "conditional": self.conditional, "receptive_field_px": self.receptive_field,
                "input_size": list(self.input_size) if self.input_size else None,
                "parameters": sum(p.numel() for p in self.parameters())}

    def forward(self, mask: torch.Tensor, image: torch.Tensor | None = None) -> torch.Tensor:
        """Logit that ``mask`` (probabilities or a ground-truth mask) is real: (N,), or (N, h, w) for ``patch``."""
        if self.conditional:
            if image is None:
                raise ValueError("a conditional discriminator needs the B-mode image")
            x = torch.cat([image, mask], dim=1)
        else:
            x = mask
        if self.head_type == "flatten" and tuple(x.shape[-2:]) != self.input_size:
            raise ValueError(f"discriminator built for {list(self.input_size)} got {list(x.shape[-2:])}; "
                             "the flatten head is sized from data.image_size; use discriminator.head=patch or global for mixed sizes")
        f = self.features(x)
        if self.head_type == "patch":
            return self.fc(f).squeeze(1)
        return self.fc(torch.flatten(self.pool(f), 1)).squeeze(1)
