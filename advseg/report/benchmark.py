"""Benchmark result files: a generated Markdown body, a kept commentary section, and the JSON beside it.

Each ``scripts/bench_*.py`` regenerates its whole ``benchmarks/<name>.md`` and ``<name>.json``; the
only hand-written part is the section from :data:`COMMENTARY` to the end of the file, which a
rerun keeps as it was.
"""

from __future__ import annotations

import os
import shlex
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Callable

from ..jsonio import write_json

COMMENTARY = "## Commentary"
PLACEHOLDER = f"{COMMENTARY}\n\n(Hand-written discussion goes here; the script keeps this section when it reruns.)\n"


def kept_commentary(md: Path) -> str:
    """The commentary section of an existing results file (a placeholder when there is none)."""
    try:
        text = Path(md).read_text()
    except OSError:
        return PLACEHOLDER
    at = text.find("\n" + COMMENTARY)
    return text[at + 1:] if at >= 0 else PLACEHOLDER


def write_report(out_dir: Path, name: str, body: str, data: dict[str, Any]) -> Path:
    """Write ``name.md`` (``body`` + the kept commentary) and ``name.json`` whole, each by a rename."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    md = out_dir / f"{name}.md"
    text = body.rstrip() + "\n\n" + kept_commentary(md).rstrip() + "\n"
    tmp = md.with_name(md.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, md)
    write_json(out_dir / f"{name}.json", data)
    return md


def provenance(script: str, argv: list[str] | None = None, threads: int | None = None) -> dict[str, Any]:
    """What produced a results file: the command as run, the git commit and the machine (CPU model, flags, threads)."""
    from ..provenance import git_commit, hardware

    args = sys.argv[1:] if argv is None else argv
    hw = hardware()
    if threads is not None:
        hw["cpu_threads"] = threads
    # The results files a benchmark run rewrites do not make the code it measured dirty.
    return {"command": " ".join(["python", script, *map(shlex.quote, args)]), "commit": git_commit(ignore=("benchmarks/",)),
            "hardware": hw}


def produced_by(prov: dict[str, Any]) -> str:
    """The header sentence for :func:`provenance`: ``Produced by `python ...` at commit `...` on <CPU>.``"""
    from ..provenance import describe_hardware

    return (f"Produced by `{prov['command']}` at commit `{prov['commit']}` on "
            f"{describe_hardware(prov['hardware'])}.")


def md_table(header: list[str], rows: list[list[Any]]) -> list[str]:
    """Markdown table lines."""
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return out


def _no_sync() -> None:
    return None


def timed_calls(fn: Callable[[], Any], n: int, warmup: int = 0,
                sync: Callable[[], Any] = _no_sync) -> tuple[float, list[float]]:
    """Seconds of the first ``warmup`` calls of ``fn`` together, then the seconds of each of the next ``n``.

    ``sync`` runs before each clock read (e.g. ``torch.cuda.synchronize``), so queued device work is counted
    in the call that queued it."""
    sync()
    t0 = time.perf_counter()
    for _ in range(warmup):
        fn()
    sync()
    warm = time.perf_counter() - t0
    times = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - t)
    return warm, times


def median_seconds(fn: Callable[[], Any], n: int, warmup: int = 1, sync: Callable[[], Any] = _no_sync) -> float:
    """Median seconds of ``n`` calls of ``fn`` after ``warmup`` untimed ones (allocator, kernel and primitive caches)."""
    if n < 1:
        raise ValueError(f"n={n}: at least one timed call is needed")
    return statistics.median(timed_calls(fn, n, warmup, sync)[1])
