"""Summary statistics over the finite values of a sequence (NaN marks an undefined value)."""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np


def finite(values: Iterable[float]) -> np.ndarray:
    a = np.array(list(values), dtype=float)
    return a[np.isfinite(a)]


def mean_std(values: Iterable[float], median: bool = False) -> dict[str, float | int]:
    """``mean``, ``std`` (population), optionally ``median``, and ``n`` over the finite values."""
    v = finite(values)
    out: dict[str, float | int] = {"mean": float(v.mean()) if v.size else math.nan,
                                   "std": float(v.std()) if v.size else math.nan}
    if median:
        out["median"] = float(np.median(v)) if v.size else math.nan
    out["n"] = int(v.size)
    return out
