"""Sweep-grouped, seeded splits: no sweep contributes frames to two splits.

The paper's own code split frames at random, so neighbouring frames of one sweep leaked into
validation. Here whole sweeps are assigned, by ratio or by k-fold, and the result is saved to
``splits.json`` so that a run can be repeated from the file.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..jsonio import write_json
from .format import IMAGE_DIR, list_stems, read_manifest

SPLIT_NAMES = ("train", "val", "test")


def sweep_of(root: str | Path) -> dict[str, str]:
    """Map image id -> sweep id (from ``manifest.csv``; without one each image is its own sweep)."""
    root = Path(root)
    ids = list_stems(root / IMAGE_DIR)
    rows = read_manifest(root)
    if rows is None:
        return {i: i for i in ids}
    table = {r["id"]: r["sweep"] for r in rows}
    return {i: table.get(i, i) for i in ids}


def make_splits(
    sweeps: dict[str, str],
    val_fraction: float = 0.2,
    test_fraction: float = 0.0,
    seed: int = 0,
    n_folds: int | None = None,
    fold: int | None = None,
) -> dict[str, list[str]]:
    """Assign whole sweeps to train/val(/test).

    With ``n_folds`` the sweeps (after removing the test share) are dealt into folds and ``fold``
    selects the validation fold; otherwise ``val_fraction`` of the sweeps goes to validation.
    """
    if not 0 <= val_fraction < 1 or not 0 <= test_fraction < 1 or val_fraction + test_fraction >= 1:
        raise ValueError(f"val_fraction={val_fraction} and test_fraction={test_fraction} must be in [0, 1) with sum < 1")
    groups = sorted(set(sweeps.values()))
    rng = np.random.default_rng(seed)
    order = [groups[i] for i in rng.permutation(len(groups))]
    n_test = int(round(test_fraction * len(order)))
    test, rest = order[:n_test], order[n_test:]
    if n_folds is not None:
        if n_folds < 2 or fold is None or not 0 <= fold < n_folds:
            raise ValueError(f"fold must be in [0, {n_folds}) with n_folds >= 2, got fold={fold}")
        if len(rest) < n_folds:
            raise ValueError(f"{len(rest)} sweeps cannot make {n_folds} folds")
        val = rest[fold::n_folds]
    else:
        n_val = int(round(val_fraction * len(rest)))
        if val_fraction > 0 and len(rest) >= 2:
            n_val = min(max(n_val, 1), len(rest) - 1)
        val = rest[:n_val]
    val_set, test_set = set(val), set(test)
    out: dict[str, list[str]] = {k: [] for k in SPLIT_NAMES}
    for image_id in sorted(sweeps):
        g = sweeps[image_id]
        out["test" if g in test_set else "val" if g in val_set else "train"].append(image_id)
    return out


def save_splits(splits: dict[str, list[str]], path: str | Path, meta: dict | None = None) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, {"meta": meta or {}, **splits}, indent=1)


def load_splits(path: str | Path) -> dict[str, list[str]]:
    """Read ``splits.json``; errors name the file and the missing split."""
    path = Path(path)
    try:
        raw = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: cannot read splits ({e})") from None
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: splits must be an object with 'train' and 'val' lists, got a {type(raw).__name__}")
    missing = [k for k in ("train", "val") if not isinstance(raw.get(k), list)]
    if missing:
        raise ValueError(f"{path}: missing split list(s) {missing}")
    return {k: list(raw.get(k, [])) for k in SPLIT_NAMES}
