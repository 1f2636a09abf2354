"""Ablation tables (paper Table I) from run folders.

A run folder is recognised by ``config.yaml`` (written by ``train``) and ``eval/metrics.json`` +
``eval/per_image.csv`` (written by ``eval``). Rows are keyed by the run's ``run_name`` from its
config (not its folder name); several seeds or folds of one row give mean +- std over runs with
``n``. A paired Wilcoxon signed-rank test compares each row with a baseline row on per-image
values (averaged over the row's runs, paired by frame id).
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

from ..stats import mean_std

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


@dataclass
class Row:
    name: str
    runs: list[Path] = field(default_factory=list)
    values: dict[str, list[float]] = field(default_factory=dict)  # metric -> one mean per run
    per_image: dict[str, list[float]] = field(default_factory=dict)  # frame id -> test metric per run
    sweeps: dict[str, tuple[str, int]] = field(default_factory=dict)

    def stat(self, key: str) -> tuple[float, float, int]:
        s = mean_std(self.values.get(key, []))
        return s["mean"], s["std"], s["n"]


def find_runs(root: Path) -> list[Path]:
    return sorted(p.parent for p in Path(root).rglob("config.yaml") if (p.parent / "eval" / "metrics.json").exists())


def load_rows(root: Path) -> dict[str, Row]:
    rows: dict[str, Row] = {}
    for run in find_runs(root):
        cfg = yaml.safe_load((run / "config.yaml").read_text()) or {}
        name = str(cfg.get("run_name") or run.name)
        row = rows.setdefault(name, Row(name))
        row.runs.append(run)
        metrics = json.loads((run / "eval" / "metrics.json").read_text())
        for key, *_ in COLUMNS:
            m = metrics.get(key, {})
            row.values.setdefault(key, []).append(float(m.get("mean", math.nan)) if isinstance(m, dict) else math.nan)
        per_image = run / "eval" / "per_image.csv"
        if per_image.exists():
            for r in csv.DictReader(per_image.open()):
                v = r.get(TEST_METRIC, "")
                if v not in ("", "nan"):
                    row.per_image.setdefault(r["id"], []).append(float(v))
                    row.sweeps[r["id"]] = (r.get("sweep", ""), int(float(r.get("frame", 0) or 0)))
    return rows


def paired_test(row: Row, base: Row) -> tuple[float, int]:
    """Wilcoxon signed-rank p-value of the row against the baseline on per-image IoU, and n pairs."""
    ids = sorted(set(row.per_image) & set(base.per_image))
    a = np.array([np.mean(row.per_image[i]) for i in ids])
    b = np.array([np.mean(base.per_image[i]) for i in ids])
    if len(ids) < 2 or np.allclose(a, b):
        return math.nan, len(ids)
    return float(wilcoxon(a, b).pvalue), len(ids)


def _best(rows: list[Row]) -> dict[str, set[str]]:
    """Per column, the rows holding the best mean (all of them when tied)."""
    best = {}
    for key, _, _, higher, _ in COLUMNS:
        vals = {r.name: r.stat(key)[0] for r in rows if np.isfinite(r.stat(key)[0])}
        if vals:
            top = max(vals.values()) if higher else min(vals.values())
            best[key] = {n for n, v in vals.items() if abs(v - top) <= 1e-12 * max(1.0, abs(top))}
    return best


def _cell(row: Row, key: str, fmt: str) -> str:
    mean, std, n = row.stat(key)
    if n == 0:
        return "-"
    return f"{fmt.format(mean)} +- {fmt.format(std)}"


def build_tables(rows: dict[str, Row], order: list[str] | None = None, baseline: str | None = None) -> dict[str, str]:
    """Markdown, LaTeX (booktabs) and CSV text of the table."""
    names = [n for n in (order or []) if n in rows] + sorted(n for n in rows if n not in (order or []))
    table = [rows[n] for n in names]
    best = _best(table)
    base = rows.get(baseline) if baseline else None
    p_title = f"p (IoU vs {baseline})" if base else None

    md_head = ["Method", "n"] + [c[1] for c in COLUMNS] + ([p_title] if base else [])
    md = ["| " + " | ".join(md_head) + " |", "|" + "---|" * len(md_head)]
    tex_cols = "l" + "c" * (len(COLUMNS) + 1 + (1 if base else 0))
    tex_head = ["Method", "$n$"] + [c[2] for c in COLUMNS] + ([f"$p$ (IoU vs {_tex(baseline)})"] if base else [])
    tex = [r"\begin{tabular}{" + tex_cols + "}", r"\toprule", " & ".join(tex_head) + r" \\", r"\midrule"]
    csv_rows = [["method", "n"] + [f"{c[0]}_{s}" for c in COLUMNS for s in ("mean", "std")] + (["p_iou"] if base else [])]
    for r in table:
        n = len(r.runs)
        md_cells, tex_cells, csv_cells = [], [], []
        for key, _, _, _, fmt in COLUMNS:
            cell = _cell(r, key, fmt)
            mark = r.name in best.get(key, set())
            md_cells.append(f"**{cell}**" if mark and cell != "-" else cell)
            tcell = cell.replace(" +- ", r" $\pm$ ")
            tex_cells.append(r"\textbf{" + tcell + "}" if mark and cell != "-" else tcell)
            mean, std, _ = r.stat(key)
            csv_cells += [mean, std]
        extra_md, extra_tex, extra_csv = [], [], []
        if base:
            if r.name == baseline:
                extra_md, extra_tex, extra_csv = ["baseline"], ["baseline"], [""]
            else:
                p, _ = paired_test(r, base)
                txt = "-" if not np.isfinite(p) else (f"{p:.3g}" if p >= 1e-4 else "<1e-4")
                extra_md, extra_tex, extra_csv = [txt], [txt.replace("<", "$<$")], [p]
        md.append("| " + " | ".join([r.name, str(n)] + md_cells + extra_md) + " |")
        tex.append(" & ".join([_tex(r.name), str(n)] + tex_cells + extra_tex) + r" \\")
        csv_rows.append([r.name, n] + csv_cells + extra_csv)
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
    all_sweeps = sorted({s for r in rows.values() for s, _ in r.sweeps.values()})
    if not all_sweeps:
        return None
    sweep = sweep or all_sweeps[0]
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for n in names:
        r = rows[n]
        pts = sorted((f, np.mean(r.per_image[i])) for i, (s, f) in r.sweeps.items() if s == sweep)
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
