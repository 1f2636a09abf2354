"""Training augmentations from config (albumentations 2.0.8), applied to image and mask together.

A config is a list of ``{name: <albumentations class>, p: ..., <params>}``; the paper's table (flip 30 %,
contrast +-10 % 30 %, noise 20 %, blur 20 %) is ``configs/augment/paper.yaml``. ``Compose(seed=...)`` owns its RNG; the dataset re-seeds it for
every (seed, epoch, item), so DataLoader workers never repeat each other and a resumed run
replays exactly the augmentations of an uninterrupted one.
"""

from __future__ import annotations

import os
from typing import Any, Sequence

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

import albumentations as A  # noqa: E402


def build_augmentation(spec: Sequence[dict[str, Any]] | None, seed: int | None = 0) -> A.Compose | None:
    """Build a Compose from a list of transform specs; unknown names or parameters name the entry."""
    if not spec:
        return None
    transforms = []
    for i, entry in enumerate(spec):
        entry = dict(entry)
        name = entry.pop("name", None)
        cls = getattr(A, str(name), None)
        if cls is None or not isinstance(cls, type):
            raise ValueError(f"augment[{i}]: unknown albumentations transform '{name}'")
        params = {k: tuple(v) if isinstance(v, (list, tuple)) else v for k, v in entry.items()}
        try:
            transforms.append(cls(**params))
        except (TypeError, ValueError) as e:
            raise ValueError(f"augment[{i}] ({name}): bad parameters {params}: {e}") from None
    return A.Compose(transforms, seed=seed, strict=True)
