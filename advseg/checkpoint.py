"""Safe checkpoint loading: ``torch.load(weights_only=True)``, every failure one line naming the file.

A checkpoint shared between groups is untrusted input: ``weights_only=True`` refuses any pickle
that would construct arbitrary objects (and so run code). AdvSeg's checkpoints hold only plain
tensors, numbers, strings and containers, so they load this way.
"""

from __future__ import annotations

import pickle
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # torch loads when a checkpoint does: CheckpointError alone must not pull it in
    import torch


class CheckpointError(ValueError):
    """A checkpoint file is missing, unreadable, unsafe or not an AdvSeg checkpoint."""


def load_checkpoint(path: str | Path, key: str = "ckpt_path") -> dict[str, Any]:
    """Load a checkpoint's dictionary on the CPU, refusing code-running pickles."""
    p = Path(str(path))
    if p.is_dir():
        raise CheckpointError(f"{key}={p}: is a folder, not a checkpoint file (e.g. {p}/checkpoints/best.ckpt)")
    if not p.is_file():
        raise CheckpointError(f"{key}={p}: checkpoint not found")
    if p.stat().st_size == 0:
        raise CheckpointError(f"{key}={p}: empty file, not a checkpoint")
    import torch

    try:
        with warnings.catch_warnings():  # e.g. "Detected pickle protocol 4": the refusal below says it all
            warnings.simplefilter("ignore")
            obj = torch.load(p, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else ""
        if "weights_only" in str(e) or "Unsupported global" in str(e):
            raise CheckpointError(f"{key}={p}: refused, the file holds objects that would run code when loaded "
                                  f"(only plain tensors and numbers are accepted)") from None
        raise CheckpointError(f"{key}={p}: not a readable checkpoint ({first[:120]})") from None
    except Exception as e:  # torch raises many kinds on a truncated or foreign file (IndexError, EOFError, ...)
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise CheckpointError(f"{key}={p}: truncated or not a checkpoint ({first[:120]})") from None
    if not isinstance(obj, dict):
        raise CheckpointError(f"{key}={p}: holds a {type(obj).__name__}, not a checkpoint dictionary")
    return obj


def load_training_checkpoint(path: str | Path, key: str = "ckpt_path") -> dict[str, Any]:
    """An AdvSeg training checkpoint: its hyperparameters name the generator, its state holds it."""
    ckpt = load_checkpoint(path, key)
    hp = ckpt.get("hyper_parameters")
    if not isinstance(hp, dict) or "generator" not in hp or "state_dict" not in ckpt:
        raise CheckpointError(f"{key}={path}: not an AdvSeg training checkpoint (no generator hyperparameters)")
    return ckpt


def load_state_into(module: torch.nn.Module, state: dict[str, torch.Tensor], key: str, path: str | Path,
                    strict: bool = True) -> tuple[list[str], list[str]]:
    """``load_state_dict`` with an architecture mismatch reported as one line naming the file."""
    try:
        missing, unexpected = module.load_state_dict(state, strict=strict)
    except RuntimeError as e:
        lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
        detail = lines[1] if len(lines) > 1 else lines[0]
        raise CheckpointError(f"{key}={path}: weights do not fit this architecture ({detail[:160]})") from None
    return list(missing), list(unexpected)
