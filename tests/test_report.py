"""Ablation tables from fake run folders with known metrics."""

import csv
import json
from pathlib import Path

import pytest
import yaml

from advseg.report.table import build_tables, load_rows, write_report

METRICS = ("recall", "precision", "iou", "continuity", "tip_error_mm", "angle_error_deg", "center_error_mm", "time_ms")


def fake_run(root: Path, folder: str, name: str, seed: int, values: dict, per_image: list[float]):
    run = root / folder
    (run / "eval").mkdir(parents=True)
    (run / "config.yaml").write_text(yaml.safe_dump({"run_name": name, "seed": seed}))
    (run / "eval" / "metrics.json").write_text(json.dumps({k: {"mean": v, "std": 0, "median": v, "n": 4}
                                                           for k, v in values.items()}))
    with (run / "eval" / "per_image.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["id", "sweep", "frame", "iou"])
        for i, v in enumerate(per_image):
            w.writerow([f"s0_f{i}", "s0", i, v])


def base_values(**kw):
    v = dict(recall=0.8, precision=0.7, iou=0.6, continuity=0.9, tip_error_mm=0.5, angle_error_deg=2.0,
             center_error_mm=0.2, time_ms=5.0)
    v.update(kw)
    return v


@pytest.fixture
def runs(tmp_path):
    # Folder names deliberately say nothing: rows come from each run's config.
    ious_a = [0.5, 0.6, 0.55, 0.65, 0.6, 0.58, 0.62, 0.57]
    fake_run(tmp_path, "r1", "A", 0, base_values(iou=0.6, tip_error_mm=0.4), ious_a)
    fake_run(tmp_path, "r2", "A", 1, base_values(iou=0.7, tip_error_mm=0.6), ious_a)
    fake_run(tmp_path, "r3", "B", 0, base_values(iou=0.8, recall=0.9, time_ms=7.0), [v + 0.2 for v in ious_a])
    return tmp_path


def test_rows_from_configs_with_mean_and_std(runs):
    rows = load_rows(runs)
    assert sorted(rows) == ["A", "B"] and len(rows["A"].runs) == 2
    assert rows["A"].stat("iou") == pytest.approx((0.65, 0.05, 2))


def test_markdown_and_latex_tables(runs):
    t = build_tables(load_rows(runs), order=["B", "A"], baseline="A")
    expected_md = (
        "| Method | n | Recall | Precision | IoU | Continuity | Tip error (mm) | Angle error (deg) | Centre error (mm) | "
        "Time (ms) | p (IoU vs A) |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|\n"
        "| B | 1 | **0.90 +- 0.00** | **0.70 +- 0.00** | **0.80 +- 0.00** | **0.90 +- 0.00** | **0.50 +- 0.00** | "
        "**2.00 +- 0.00** | **0.20 +- 0.00** | 7.0 +- 0.0 | 0.00781 |\n"
        "| A | 2 | 0.80 +- 0.00 | **0.70 +- 0.00** | 0.65 +- 0.05 | **0.90 +- 0.00** | **0.50 +- 0.10** | "
        "**2.00 +- 0.00** | **0.20 +- 0.00** | **5.0 +- 0.0** | baseline |\n"
    )
    assert t["md"] == expected_md
    expected_tex = (
        "\\begin{tabular}{lcccccccccc}\n\\toprule\n"
        "Method & $n$ & Recall & Precision & IoU & Continuity & Tip error (mm) & Angle error ($^\\circ$) & "
        "Centre error (mm) & Time (ms) & $p$ (IoU vs A) \\\\\n\\midrule\n"
        "B & 1 & \\textbf{0.90 $\\pm$ 0.00} & \\textbf{0.70 $\\pm$ 0.00} & \\textbf{0.80 $\\pm$ 0.00} & "
        "\\textbf{0.90 $\\pm$ 0.00} & \\textbf{0.50 $\\pm$ 0.00} & \\textbf{2.00 $\\pm$ 0.00} & "
        "\\textbf{0.20 $\\pm$ 0.00} & 7.0 $\\pm$ 0.0 & 0.00781 \\\\\n"
        "A & 2 & 0.80 $\\pm$ 0.00 & \\textbf{0.70 $\\pm$ 0.00} & 0.65 $\\pm$ 0.05 & \\textbf{0.90 $\\pm$ 0.00} & "
        "\\textbf{0.50 $\\pm$ 0.10} & \\textbf{2.00 $\\pm$ 0.00} & \\textbf{0.20 $\\pm$ 0.00} & "
        "\\textbf{5.0 $\\pm$ 0.0} & baseline \\\\\n"
        "\\bottomrule\n\\end{tabular}\n"
    )
    assert t["tex"] == expected_tex
    lines = t["csv"].splitlines()
    assert lines[0].startswith("method,n,recall_mean,recall_std") and lines[1].startswith("B,1,0.9,0,")


def test_write_report_files_and_errors(runs, tmp_path):
    out = tmp_path / "report"
    write_report(runs, out, baseline="A")
    for f in ("table.md", "table.tex", "table.csv", "fig7_iou_sweep.png"):
        assert (out / f).exists()
    with pytest.raises(ValueError, match="baseline 'Z' is not a row"):
        write_report(runs, out, baseline="Z")
    with pytest.raises(ValueError, match="no run folder"):
        write_report(tmp_path / "empty", out)
