"""One run folder, one writer: ``<run>/.lock`` holds the writer's pid and host while it trains.

A second ``train.py`` into the same ``paths.output_dir`` is refused while the first lives. A lock
left by a crash (its pid no longer runs on this host) is recognised as stale and taken over.
"""

from __future__ import annotations

import json
import os
import socket
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

LOCK = ".lock"


class RunFolderBusy(ValueError):
    """Another live process is writing the run folder (bad input: exit 2)."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, owned by someone else
        return True
    return True


def _holder(path: Path) -> dict | None:
    try:
        info = json.loads(path.read_text())
        return info if isinstance(info, dict) else {}
    except (OSError, ValueError):
        return {}  # unreadable: a writer died while writing it


def check_free(folder: Path, key: str = "paths.output_dir") -> None:
    """Refuse early (before data or models are built) when a live writer holds the folder's lock."""
    path = Path(folder) / LOCK
    if not path.exists():
        return
    held = _holder(path)
    pid, host = held.get("pid"), held.get("host")
    if isinstance(pid, int) and (host != socket.gethostname() or _alive(pid)):
        where = f" on host {host}" if host != socket.gethostname() else ""
        raise RunFolderBusy(f"{key}={folder}: another run (pid {pid}{where}) is writing this folder ({path}); wait "
                            "for it, or choose another paths.output_dir")


@contextmanager
def run_folder_lock(folder: Path, key: str = "paths.output_dir") -> Iterator[Path]:
    """Hold ``folder/.lock`` for the duration; refuse (:class:`RunFolderBusy`) when a live writer holds it."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK
    me = {"pid": os.getpid(), "host": socket.gethostname()}
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            held = _holder(path)
            pid, host = held.get("pid"), held.get("host")
            if isinstance(pid, int) and host == me["host"] and not _alive(pid):
                path.unlink(missing_ok=True)  # stale: its writer crashed
                continue
            if isinstance(pid, int) and host != me["host"]:
                raise RunFolderBusy(f"{key}={folder}: locked by pid {pid} on host {host} ({path}); if that run is gone, "
                                    "delete the lock file") from None
            if isinstance(pid, int):
                raise RunFolderBusy(f"{key}={folder}: another run (pid {pid}) is writing this folder; wait for it or "
                                    "choose another paths.output_dir") from None
            path.unlink(missing_ok=True)  # empty or unreadable: its writer died while writing it
            continue
        with os.fdopen(fd, "w") as f:
            json.dump(me, f)
        break
    else:  # another writer took it between our two tries
        raise RunFolderBusy(f"{key}={folder}: another run is writing this folder; choose another paths.output_dir")
    try:
        yield path
    finally:
        if (_holder(path) or {}).get("pid") == me["pid"]:
            path.unlink(missing_ok=True)
