"""Test-time adaptation to a user's recording: batch-norm statistics re-estimated on its own frames.

A network trained on composites normalises each layer with the mean and variance of composite
features; on another scanner those statistics are off and every later layer sees shifted inputs.
Re-estimating them on unlabelled frames of the target (AdaBN, Li et al. 2016) changes nothing
else: the weights, the affine parameters of the normalisation and the decision rule stay as trained.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np

if TYPE_CHECKING:  # torch loads on first use: a deployed export's command never needs it
    import torch
    from torch import nn

ADAPT_MODES = ("none", "bn")


def batchnorm_layers(module: nn.Module) -> list[nn.modules.batchnorm._BatchNorm]:
    from torch import nn

    bn_types = (nn.BatchNorm1d, nn.BatchNorm2d, nn.BatchNorm3d, nn.SyncBatchNorm)
    return [m for m in module.modules() if isinstance(m, bn_types) and m.track_running_stats]


def reestimate_batchnorm(module: nn.Module, batches: Iterable[torch.Tensor]) -> int:
    """Replace every batch-norm layer's running mean and variance by those of ``batches``.

    Each batch's statistics are averaged with equal weight (PyTorch's cumulative mode), so one batch
    holding all the frames gives the target's exact statistics. Only the running statistics (and
    ``num_batches_tracked``) change; the module is left in eval mode. Returns the frames seen.
    """
    layers = batchnorm_layers(module)
    if not layers:
        raise ValueError("adapt=bn: the network has no batch-norm layer to adapt")
    saved = [m.momentum for m in layers]
    module.eval()
    for m in layers:
        m.reset_running_stats()
        m.momentum = None  # cumulative average over the batches
        m.train()
    import torch

    seen = 0
    try:
        with torch.no_grad():
            for x in batches:
                module(x)
                seen += int(x.shape[0])
    finally:
        for m, mom in zip(layers, saved):
            m.momentum = mom
        module.eval()
    if seen == 0:
        raise ValueError("adapt=bn: no frames to estimate the statistics from")
    return seen


def spread(items: Sequence, n: int) -> list:
    """``n`` items evenly spaced over ``items`` (all of them when there are fewer)."""
    if len(items) <= n:
        return list(items)
    return [items[int(i)] for i in np.linspace(0, len(items) - 1, n).round().astype(int)]


def spread_stream(items: Iterable, n: int) -> list:
    """Between ``n / 2`` and ``n`` items evenly spaced over a stream of unknown length, holding at
    most ``n`` at a time: every ``k``-th item is kept, ``k`` doubling whenever the list fills."""
    if n < 2:
        raise ValueError(f"spread_stream needs n >= 2, got {n}")
    kept: list = []
    stride = 1
    for i, item in enumerate(items):
        if i % stride:
            continue
        kept.append(item)
        if len(kept) > n:
            kept, stride = kept[::2], stride * 2
    return kept
