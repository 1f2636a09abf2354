"""Training augmentations from config (albumentations 2.0.8), applied to image and mask together.

A config is a list of ``{name: <class>, p: ..., <params>}``: an albumentations class, one of
AdvSeg's ultrasound transforms (:mod:`advseg.data.domain`) or ``usaugment.<class>``. The paper's
table (flip 30 %, contrast +-10 % 30 %, noise 20 %, blur 20 %) is ``configs/augment/paper.yaml``;
``configs/augment/domain.yaml`` is the sim-to-real randomisation. ``Compose(seed=...)`` owns its RNG; the dataset re-seeds it for
every (seed, epoch, item), so DataLoader workers never repeat each other and a resumed run
replays exactly the augmentations of an uninterrupted one.
"""

from __future__ import annotations

import os
from typing import Any, Sequence

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

import albumentations as A  # noqa: E402

from .domain import LOCAL_TRANSFORMS, seeded_usaugment  # noqa: E402


def transform_class(name: str) -> type | None:
    """The transform class a config names, or None."""
    if name.startswith("usaugment."):
        try:
            import usaugment.albumentations as usa
        except ImportError:
            raise ValueError(f"augment: '{name}' needs the usaugment package (pip install usaugment)") from None
        cls = getattr(usa, name.split(".", 1)[1], None)
        return seeded_usaugment(cls) if isinstance(cls, type) else None
    cls = LOCAL_TRANSFORMS.get(name) or getattr(A, name, None)
    return cls if isinstance(cls, type) else None


def build_augmentation(spec: Sequence[dict[str, Any]] | None, seed: int | None = 0) -> A.Compose | None:
    """Build a Compose from a list of transform specs; unknown names or parameters name the entry."""
    if not spec:
        return None
    transforms = []
    for i, entry in enumerate(spec):
        entry = dict(entry)
        name = entry.pop("name", None)
        cls = transform_class(str(name))
        if cls is None:
            raise ValueError(f"augment[{i}]: unknown transform '{name}' (albumentations, advseg.data.domain or "
                             f"usaugment.<name>)")
        params = {k: tuple(v) if isinstance(v, (list, tuple)) else v for k, v in entry.items()}
        try:
            transforms.append(cls(**params))
        except (TypeError, ValueError) as e:
            raise ValueError(f"augment[{i}] ({name}): bad parameters {params}: {e}") from None
    return A.Compose(transforms, seed=seed, strict=True)
