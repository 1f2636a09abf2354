"""Epoch-keyed sampling: every draw's key carries its epoch, so augmentation is seeded per (epoch, item)."""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Sampler


def item_seed(seed: int, epoch: int, index: int) -> int:
    """Augmentation seed of one item in one epoch."""
    return int(np.random.SeedSequence([seed, epoch, index]).generate_state(1)[0])


class EpochSampler(Sampler[int]):
    """Shuffles with a permutation seeded by (seed, epoch) and yields ``epoch * n + index``.

    Encoding the epoch in the key lets the dataset seed augmentation per (epoch, item) even inside
    persistent worker processes. Under torch.distributed each rank takes every world-size-th item
    of the same permutation (padded to equal length).

    ``samples`` (shuffled only): an epoch is the next ``samples`` items of an endless stream of
    permutations (one per pass, seeded by (seed, pass)), so every frame is drawn once before any
    is drawn again, and an epoch's length no longer grows with the dataset (nnU-Net's fixed
    iterations per epoch).
    """

    def __init__(self, n: int, seed: int = 0, shuffle: bool = True, samples: int | None = None):
        self.n, self.seed, self.shuffle, self.epoch = int(n), int(seed), shuffle, 0
        self.samples = int(samples) if samples is not None and shuffle else None

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def _shard(self) -> tuple[int, int]:
        dist = torch.distributed
        if dist.is_available() and dist.is_initialized():
            return dist.get_rank(), dist.get_world_size()
        return 0, 1

    def _order(self) -> np.ndarray:
        if not self.shuffle:
            return np.arange(self.n)
        if self.samples is None:
            return np.random.default_rng([self.seed, self.epoch]).permutation(self.n)
        start = self.epoch * self.samples
        passes = range(start // self.n, (start + self.samples - 1) // self.n + 1)
        stream = np.concatenate([np.random.default_rng([self.seed, 1 << 20, p]).permutation(self.n) for p in passes])
        first = passes[0] * self.n
        return stream[start - first:start - first + self.samples]

    @property
    def per_epoch(self) -> int:
        return self.n if self.samples is None else self.samples

    def __iter__(self):
        rank, world = self._shard()
        order = self._order()
        if world > 1:
            total = -(-self.per_epoch // world) * world
            order = np.resize(order, total)[rank::world]
        return iter((self.epoch * self.n + order).tolist())

    def __len__(self) -> int:
        rank, world = self._shard()
        return -(-self.per_epoch // world) if world > 1 else self.per_epoch
