"""Ablation tables (paper Table I) from run folders.

A run folder is recognised by ``config.yaml`` (written by ``train``) and ``eval/metrics.json`` +
``eval/per_image.csv`` (written by ``eval``). Rows are keyed by the run's ``run_name`` (not its
folder name). Statistics, each with its unit named in the table:

- a cell is ``mean +- std`` over the test frames (the paper's), the mean and the frame std each
  averaged over the row's runs (seeds or folds);
- ``IoU (seeds)`` is the mean +- sample std of the per-run mean IoU over the row's runs;
- ``Missed`` counts frames with a needle where none was found, over all of the row's runs;
- against a baseline row: the mean IoU difference with a 95 % bootstrap interval and a paired
  Wilcoxon signed-rank test, both over per-sweep means (frames of one sweep are correlated, so
  the sweep, not the frame, is the unit).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from scipy.stats import wilcoxon

from ..stats import finite

# (key in metrics.json, column title, LaTeX title, higher is better, format)
COLUMNS = [
    ("recall", "Recall", "Recall", True, "{:.2f}"),
    ("precision", "Precision", "Precision", True, "{:.2f}"),
    ("iou", "IoU", "IoU", True, "{:.2f}"),
    ("continuity", "Continuity", "Continuity", True, "{:.2f}"),
    ("tip_error_mm", "Tip error (mm)", r"Tip error (mm)", False, "{:.2f}"),
    ("angle_error_deg", "Angle error (deg)", r"Angle error ($^\circ$)", False, "{:.2f}"),
    ("center_error_mm", "Centre error (mm)", r"Centre error (mm)", False, "{:.2f}"),
    ("time_ms", "Time (ms)", "Time (ms)", False, "{:.1f}"),
]
TEST_METRIC = "iou"
N_BOOTSTRAP = 10000


@dataclass
class RunResult:
    """One evaluated run: per-run means and, per frame, every metric of ``per_image.csv``."""

    path: Path
    seed: object = None
    commit: str | None = None
    phase: str | None = None
    means: dict[str, float] = field(default_factory=dict)
    frame_std: dict[str, float] = field(default_factory=dict)
    per_frame: dict[str, dict[str, float]] = field(default_factory=dict)  # metric -> frame id -> value
    sweep_of: dict[str, str] = field(default_factory=dict)
    frame_no: dict[str, int] = field(default_factory=dict)
    missed: int = 0
    with_needle: int = 0

    def sweep_means(self, key: str) -> dict[str, float]:
        by: dict[str, list[float]] = {}
        for fid, v in self.per_frame.get(key, {}).items():
            by.setdefault(self.sweep_of.get(fid, fid), []).append(v)
        return {s: float(np.mean(v)) for s, v in by.items()}


@dataclass
class Row:
    name: str
    results: list[RunResult] = field(default_factory=list)

    @property
    def runs(self) -> list[Path]:
        return [r.path for r in self.results]

    def mean(self, key: str) -> float:
        v = finite(r.means.get(key, math.nan) for r in self.results)
        return float(v.mean()) if v.size else math.nan

    def frame_std(self, key: str) -> float:
        v = finite(r.frame_std.get(key, math.nan) for r in self.results)
        return float(v.mean()) if v.size else math.nan

    def seed_std(self, key: str) -> float:
        v = finite(r.means.get(key, math.nan) for r in self.results)
        return float(v.std(ddof=1)) if v.size > 1 else math.nan

    def sweep_means(self, key: str = TEST_METRIC) -> dict[str, float]:
        """Per test sweep: the mean over its frames, averaged over the row's runs."""
        by: dict[str, list[float]] = {}
        for r in self.results:
            for s, v in r.sweep_means(key).items():
                by.setdefault(s, []).append(v)
        return {s: float(np.mean(v)) for s, v in by.items()}

    def per_frame_mean(self, key: str = TEST_METRIC) -> dict[str, float]:
        by: dict[str, list[float]] = {}
        for r in self.results:
            for fid, v in r.per_frame.get(key, {}).items():
                by.setdefault(fid, []).append(v)
        return {f: float(np.mean(v)) for f, v in by.items()}

    def label(self, attr: str) -> str:
        values = sorted({str(getattr(r, attr)) for r in self.results if getattr(r, attr) is not None})
        return " ".join(values) if values else "-"


def find_runs(root: Path) -> list[Path]:
    return sorted(p.parent for p in Path(root).rglob("config.yaml") if (p.parent / "eval" / "metrics.json").exists())


def _float(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def load_run(run: Path) -> RunResult:
    cfg = yaml.safe_load((run / "config.yaml").read_text()) or {}
    metrics = json.loads((run / "eval" / "metrics.json").read_text())
    meta = json.loads((run / "meta.json").read_text()) if (run / "meta.json").is_file() else {}
    res = RunResult(run, seed=cfg.get("seed"), commit=meta.get("git_commit"),
                    phase=(metrics.get("source") or {}).get("checkpoint_phase"),
                    missed=int(metrics.get("missed_frames", 0) or 0),
                    with_needle=int(metrics.get("n_frames_with_needle", 0) or 0))
    for key, *_ in COLUMNS:
        m = metrics.get(key, {})
        res.means[key] = _float(m.get("mean")) if isinstance(m, dict) else math.nan
        res.frame_std[key] = _float(m.get("std")) if isinstance(m, dict) else math.nan
    per_image = run / "eval" / "per_image.csv"
    if per_image.exists():
        for r in csv.DictReader(per_image.open()):
            res.sweep_of[r["id"]] = r.get("sweep", "") or r["id"]
            res.frame_no[r["id"]] = int(_float(r.get("frame", 0)) or 0)
            for key, *_ in COLUMNS:
                v = _float(r.get(key, ""))
                if math.isfinite(v):
                    res.per_frame.setdefault(key, {})[r["id"]] = v
    return res


def load_rows(root: Path) -> dict[str, Row]:
    rows: dict[str, Row] = {}
    for run in find_runs(root):
        cfg = yaml.safe_load((run / "config.yaml").read_text()) or {}
        name = str(cfg.get("run_name") or run.name)
        rows.setdefault(name, Row(name)).results.append(load_run(run))
    return rows


@dataclass
class Comparison:
    n_sweeps: int
    delta: float
    low: float
    high: float
    p: float


def compare(row: Row, base: Row, key: str = TEST_METRIC, seed: int = 0) -> Comparison:
    """Mean per-sweep difference row - base, its bootstrap 95 % interval and the Wilcoxon p, over sweeps."""
    a_s, b_s = row.sweep_means(key), base.sweep_means(key)
    sweeps = sorted(set(a_s) & set(b_s))
    d = np.array([a_s[s] - b_s[s] for s in sweeps])
    if d.size == 0:
        return Comparison(0, math.nan, math.nan, math.nan, math.nan)
    rng = np.random.default_rng(seed)
    boot = d[rng.integers(0, d.size, size=(N_BOOTSTRAP, d.size))].mean(axis=1)
    low, high = (float(v) for v in np.percentile(boot, [2.5, 97.5]))
    p = float(wilcoxon(d).pvalue) if d.size >= 2 and not np.allclose(d, 0) else math.nan
    return Comparison(int(d.size), float(d.mean()), low, high, p)


def _best(rows: list[Row]) -> dict[str, set[str]]:
    """Per column, the rows holding the best mean (all of them when tied)."""
    best = {}
    for key, _, _, higher, _ in COLUMNS:
        vals = {r.name: r.mean(key) for r in rows if np.isfinite(r.mean(key))}
        if vals:
            top = max(vals.values()) if higher else min(vals.values())
            best[key] = {n for n, v in vals.items() if abs(v - top) <= 1e-12 * max(1.0, abs(top))}
    return best


def _pm(mean: float, std: float, fmt: str) -> str:
    if not np.isfinite(mean):
        return "-"
    return f"{fmt.format(mean)} +- {fmt.format(std) if np.isfinite(std) else '-'}"


def _p_text(p: float) -> str:
    return "-" if not np.isfinite(p) else (f"{p:.3g}" if p >= 1e-4 else "<1e-4")


def build_tables(rows: dict[str, Row], order: list[str] | None = None, baseline: str | None = None) -> dict[str, str]:
    """Markdown, LaTeX (booktabs) and CSV text of the table."""
    names = [n for n in (order or []) if n in rows] + sorted(n for n in rows if n not in (order or []))
    table = [rows[n] for n in names]
    best = _best(table)
    base = rows.get(baseline) if baseline else None
    n_sweeps = max((compare(r, base).n_sweeps for r in table if r is not base), default=0) if base else 0
    extra = ["Missed", "IoU (seeds)"]
    if base:
        extra += [f"dIoU vs {baseline} [95% CI, {n_sweeps} sweeps]", f"p (Wilcoxon, {n_sweeps} sweeps)"]
    md_head = ["Method", "Runs", "Phase"] + [c[1] for c in COLUMNS] + extra
    md = ["| " + " | ".join(md_head) + " |", "|" + "---|" * len(md_head)]
    tex_extra = ["Missed", "IoU (seeds)"] + ([f"$\\Delta$IoU vs {_tex(baseline)} [95\\% CI]", "$p$ (sweeps)"] if base else [])
    tex_head = ["Method", "Runs", "Phase"] + [c[2] for c in COLUMNS] + tex_extra
    tex = [r"\begin{tabular}{l" + "c" * (len(tex_head) - 1) + "}", r"\toprule", " & ".join(tex_head) + r" \\",
           r"\midrule"]
    csv_head = ["method", "runs", "seeds", "phase", "commit"]
    csv_head += [f"{c[0]}_{s}" for c in COLUMNS for s in ("mean", "std_frames", "std_seeds")]
    csv_head += ["missed_frames", "frames_with_needle"]
    csv_head += ["n_sweeps", "delta_iou", "delta_iou_low", "delta_iou_high", "p_iou_sweeps"] if base else []
    csv_rows = [csv_head]
    for r in table:
        md_cells, tex_cells, csv_cells = [], [], []
        for key, _, _, _, fmt in COLUMNS:
            cell = _pm(r.mean(key), r.frame_std(key), fmt)
            mark = r.name in best.get(key, set()) and cell != "-"
            md_cells.append(f"**{cell}**" if mark else cell)
            tcell = cell.replace(" +- ", r" $\pm$ ")
            tex_cells.append(r"\textbf{" + tcell + "}" if mark else tcell)
            csv_cells += [r.mean(key), r.frame_std(key), r.seed_std(key)]
        missed = f"{sum(x.missed for x in r.results)}/{sum(x.with_needle for x in r.results)}"
        seeds_cell = _pm(r.mean(TEST_METRIC), r.seed_std(TEST_METRIC), "{:.3f}")
        more = [missed, seeds_cell]
        more_csv: list = [sum(x.missed for x in r.results), sum(x.with_needle for x in r.results)]
        if base:
            if r is base:
                more += ["baseline", "baseline"]
                more_csv += ["", "", "", "", ""]
            else:
                c = compare(r, base)
                ci = "-" if not np.isfinite(c.delta) else f"{c.delta:+.3f} [{c.low:+.3f}, {c.high:+.3f}]"
                more += [ci, _p_text(c.p)]
                more_csv += [c.n_sweeps, c.delta, c.low, c.high, c.p]
        head = [r.name, str(len(r.results)), r.label("phase")]
        md.append("| " + " | ".join(head + md_cells + more) + " |")
        tex.append(" & ".join([_tex(r.name), head[1], head[2]] + tex_cells
                              + [m.replace("<", "$<$").replace(" +- ", r" $\pm$ ") for m in more]) + r" \\")
        csv_rows.append([r.name, len(r.results), r.label("seed"), r.label("phase"), r.label("commit")]
                        + csv_cells + more_csv)
    tex += [r"\bottomrule", r"\end{tabular}"]
    out_csv = "\n".join(",".join(_csv(v) for v in row) for row in csv_rows) + "\n"
    return {"md": "\n".join(md) + "\n", "tex": "\n".join(tex) + "\n", "csv": out_csv}


def _tex(s: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"), ("#", r"\#")):
        s = s.replace(a, b)
    return s


def _csv(v) -> str:
    if isinstance(v, float):
        return "" if not np.isfinite(v) else f"{v:.6g}"
    s = str(v)
    return f'"{s}"' if "," in s else s


def plot_sweep_iou(rows: dict[str, Row], path: Path, names: list[str] | None = None, sweep: str | None = None) -> str | None:
    """Per-frame IoU along one test sweep for several rows (the paper's Fig. 7)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = names or sorted(rows)
    all_sweeps = sorted({s for r in rows.values() for x in r.results for s in x.sweep_of.values()})
    if not all_sweeps:
        return None
    sweep = sweep or all_sweeps[0]
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for n in names:
        r = rows[n]
        frame_no = {fid: f for x in r.results for fid, f in x.frame_no.items()}
        sweep_of = {fid: s for x in r.results for fid, s in x.sweep_of.items()}
        pts = sorted((frame_no[i], v) for i, v in r.per_frame_mean().items() if sweep_of.get(i) == sweep)
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker=".", label=n)
    ax.set_xlabel(f"frame of test sweep {sweep}")
    ax.set_ylabel("IoU")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return sweep


def write_report(runs_root: Path, out: Path, order: list[str] | None = None, baseline: str | None = None,
                 plot_rows: list[str] | None = None) -> dict[str, str]:
    rows = load_rows(runs_root)
    if not rows:
        raise ValueError(f"runs={runs_root}: no run folder with config.yaml and eval/metrics.json under it")
    if baseline and baseline not in rows:
        raise ValueError(f"baseline '{baseline}' is not a row; rows: {sorted(rows)}")
    tables = build_tables(rows, order, baseline)
    out.mkdir(parents=True, exist_ok=True)
    for ext in ("md", "tex", "csv"):
        (out / f"table.{ext}").write_text(tables[ext])
    plot_sweep_iou(rows, out / "fig7_iou_sweep.png", plot_rows)
    return tables
