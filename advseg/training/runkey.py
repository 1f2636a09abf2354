"""A run's identity: the hash of its resolved training config and the code that trains it.

Suites (``scripts/ablate.py``) and cluster launchers use it to tell a finished run of *this*
config and code from a stale one in the same folder: a changed config or a new commit reruns.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from ..config import to_dict
from ..jsonio import read_json_or_none, write_json
from ..provenance import git_commit

KEY_FILE = "run_key.json"
# What does not change the trained model: where it is written, how it is resumed, its label.
UNHASHED = ("paths", "ckpt_path", "task_name", "run_name")
MISSING, RUNNING, TRAINED, EVALUATED, STALE = "missing", "running", "trained", "evaluated", "stale"


def config_hash(cfg: DictConfig | dict[str, Any]) -> str:
    """16 hex digits of the resolved config, with the run folder (and what derives from it) left out."""
    if isinstance(cfg, DictConfig):
        cfg = cfg.copy()
        OmegaConf.update(cfg, "paths.output_dir", "@RUN", force_add=True)  # splits_out, logger dirs, ...
    plain = to_dict(cfg) if isinstance(cfg, DictConfig) else dict(cfg)
    kept = {k: v for k, v in plain.items() if k not in UNHASHED}
    return hashlib.sha256(json.dumps(kept, sort_keys=True, default=str).encode()).hexdigest()[:16]


def code_version(root: Path | None = None) -> str:
    """The commit; a dirty tree adds the hash of its diff, so two different edits are two versions."""
    commit = git_commit(root)
    if not commit.endswith("+dirty"):
        return commit
    root = root or Path(__file__).resolve().parents[2]
    try:
        diff = subprocess.run(["git", "diff", "HEAD"], cwd=root, capture_output=True, timeout=10).stdout
    except (OSError, subprocess.TimeoutExpired):
        return commit
    return f"{commit}-{hashlib.sha256(diff).hexdigest()[:12]}"


def run_key(cfg: DictConfig | dict[str, Any], code: str | None = None) -> dict[str, str]:
    return {"config_hash": config_hash(cfg), "code": code or code_version()}


def read_key(run: Path) -> dict[str, str] | None:
    return read_json_or_none(Path(run) / KEY_FILE)


def write_key(run: Path, key: dict[str, str]) -> None:
    Path(run).mkdir(parents=True, exist_ok=True)
    write_json(Path(run) / KEY_FILE, key)


def run_state(run: Path, key: dict[str, str]) -> str:
    """``missing``, ``stale`` (another config or code), ``running`` (started, not finished), ``trained``
    or ``evaluated`` (``eval/metrics.json`` written)."""
    run = Path(run)
    if not run.exists() or not any(run.iterdir()):
        return MISSING
    saved = read_key(run)
    if saved is None or {k: saved.get(k) for k in key} != key:
        return STALE
    if (run / "eval" / "metrics.json").is_file():
        return EVALUATED
    return TRAINED if (run / "metrics.json").is_file() else RUNNING


def retire(run: Path, stale_dir: Path) -> Path:
    """Move a stale run aside (kept, never deleted) so its folder can be trained again."""
    saved = read_key(run) or {}
    base = Path(stale_dir) / f"{Path(run).name}-{saved.get('config_hash', 'nokey')[:8]}"
    dest, n = base, 1
    while dest.exists():
        dest, n = base.with_name(f"{base.name}-{n}"), n + 1
    dest.parent.mkdir(parents=True, exist_ok=True)
    Path(run).rename(dest)
    return dest
