"""Strict JSON files: NaN and infinities become null (readers other than Python's reject them), atomic writes."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any


def strict(obj: Any) -> Any:
    """A copy with every non-finite float replaced by ``None``."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    if hasattr(obj, "item") and callable(obj.item) and getattr(obj, "ndim", 1) == 0:  # numpy / torch scalars
        return strict(obj.item())
    return obj


def dumps(obj: Any, **kwargs: Any) -> str:
    return json.dumps(strict(obj), allow_nan=False, default=str, **kwargs)


def write_json(path: str | Path, obj: Any, indent: int = 2) -> None:
    """Write strict JSON atomically (a temporary file beside it, then a rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(dumps(obj, indent=indent))
    tmp.replace(path)


def read_json_or_none(path: str | Path) -> Any:
    """The parsed file, or None when it is missing, unreadable or not JSON (state files a crash may cut short)."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
