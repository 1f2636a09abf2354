"""What a user needs after Ctrl-C: where the last checkpoint is and the command that resumes from it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..config import select


def interrupted_message(cfg: Any) -> str:
    out = select(cfg, "paths.output_dir")
    if not out:
        return "interrupted"
    last = Path(str(out)) / "checkpoints" / "last.ckpt"
    if last.is_file():
        return (f"interrupted; the last checkpoint is {last} (end of the last finished epoch); resume with: "
                f"python scripts/train.py paths.output_dir={out} ckpt_path={last}")
    return f"interrupted; no checkpoint was written yet in {out}"
