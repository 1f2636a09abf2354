"""What a user needs after Ctrl-C: where the last checkpoint is and the command that resumes from it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..config import select


def last_checkpoint(run_dir: str | Path | None) -> Path | None:
    """The run's ``checkpoints/last.ckpt`` (written at the end of each finished epoch), when there is one."""
    last = Path(str(run_dir)) / "checkpoints" / "last.ckpt" if run_dir else None
    return last if last is not None and last.is_file() else None


TRAINING_TASKS = ("train", "demo", "ablate", "tune", "pretrain")
STAGED_TASKS = ("import_data", "predict", "simulate", "export")  # outputs move into place only when complete


def interrupted_message(cfg: Any) -> str:
    out = select(cfg, "paths.output_dir")
    if not out:
        return "interrupted"
    task = select(cfg, "task_name")
    if task in STAGED_TASKS:  # import_data and simulate write to out=, the others to paths.output_dir
        return f"interrupted; {task} wrote nothing: what {select(cfg, 'out') or out} held before is as it was"
    if task is not None and task not in TRAINING_TASKS:
        return f"interrupted; what {task} wrote to {out} so far may be incomplete"
    last = last_checkpoint(out)
    if last is not None:
        return (f"interrupted; the last checkpoint is {last} (end of the last finished epoch); resume with: "
                f"python scripts/train.py paths.output_dir={out} ckpt_path={last}")
    return f"interrupted; no checkpoint was written yet in {out}"
