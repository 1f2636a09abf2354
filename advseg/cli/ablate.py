"""``scripts/ablate.py`` and ``scripts/report.py``: run a suite of training runs and tabulate them."""

from __future__ import annotations

import json
import re
from pathlib import Path

import yaml
from omegaconf import DictConfig

from ..config import compose_config, strip_overrides, to_dict
from ..jsonio import write_json
from ..report.table import write_report

ROOT = Path(__file__).resolve().parents[2]
ABLATE_KEYS = ("suite", "report_dir", "task_name", "paths.output_dir", "only")


def load_suite(name: str) -> dict:
    path = Path(name) if Path(name).suffix in (".yaml", ".yml") else ROOT / "experiments" / f"{name}.yaml"
    if not path.exists():
        raise FileNotFoundError(f"suite '{name}': no file {path}")
    suite = yaml.safe_load(path.read_text())
    for key in ("runs", "seeds"):
        if key not in suite:
            raise ValueError(f"{path}: missing '{key}'")
    for i, r in enumerate(suite["runs"]):
        if "name" not in r or "experiment" not in r:
            raise ValueError(f"{path}: runs[{i}] needs 'name' and 'experiment'")
    suite["path"] = str(path)
    return suite


def slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def _ensure_test_data(suite: dict, data_dir: Path, sim_cfg: dict) -> Path:
    from ..sim import SimConfig, simulate_spec

    t = suite["test_data"]
    root = Path(t["root"]) if Path(t["root"]).is_absolute() else data_dir / t["root"]
    if not (root / "dataset.json").exists():
        simulate_spec(root, SimConfig.from_dict(sim_cfg), t["simulate"])
    return root


def ablate(cfg: DictConfig, task_overrides: list[str] | None = None) -> dict:
    from ..evaluation import evaluate
    from ..training.run import train

    if task_overrides is None:
        from hydra.core.hydra_config import HydraConfig

        task_overrides = list(HydraConfig.get().overrides.task)
    user = strip_overrides(task_overrides, ABLATE_KEYS)
    suite = load_suite(str(cfg.suite))
    out = Path(cfg.paths.output_dir)
    test_root = _ensure_test_data(suite, Path(cfg.paths.data_dir), to_dict(cfg.get("sim")))
    only = set(cfg.get("only") or [])
    done, skipped = [], []
    for row in suite["runs"]:
        if only and row["name"] not in only and slug(row["name"]) not in only:
            continue
        for seed in suite["seeds"]:
            run = out / "runs" / f"{slug(row['name'])}_seed{seed}"
            if (run / "eval" / "metrics.json").exists():
                skipped.append(str(run))
                continue
            over = [f"experiment={row['experiment']}", *suite.get("common", []), *row.get("overrides", []), *user,
                    f"seed={seed}", f"run_name='{row['name']}'", f"paths.output_dir={run}"]
            last = run / "checkpoints" / "last.ckpt"
            if not (run / "metrics.json").exists():  # not trained, or killed: train or resume
                if last.exists():
                    over.append(f"ckpt_path={last}")
                train(compose_config("train", over), overrides=over)
            ev = [f"ckpt_path={run / 'checkpoints' / 'best.ckpt'}", f"data.root={test_root}",
                  f"paths.output_dir={run / 'eval'}", "n_overlays=0"]
            evaluate(compose_config("eval", ev))
            done.append(str(run))
    report_dir = Path(cfg.get("report_dir") or out)
    names = [r["name"] for r in suite["runs"]]
    tables = write_report(out / "runs", report_dir, order=names, baseline=suite.get("baseline"),
                          plot_rows=suite.get("plot_rows"))
    from ..training.meta import git_commit

    settings = {"suite": suite["path"], "git_commit": git_commit(), "seeds": suite["seeds"],
                "common": suite.get("common", []), "user_overrides": user, "test_data": str(test_root),
                "runs_trained_or_evaluated": len(done), "runs_skipped": len(skipped),
                "run_commits": {p.name: json.loads((p / "meta.json").read_text()).get("git_commit")
                                for p in sorted((out / "runs").glob("*")) if (p / "meta.json").exists()}}
    write_json(report_dir / "settings.json", settings)
    print(tables["md"])
    return {"done": done, "skipped": skipped, "tables": tables}


def report(cfg: DictConfig) -> dict:
    out = Path(cfg.paths.output_dir)
    tables = write_report(Path(cfg.runs), out, order=list(cfg.get("order") or []) or None, baseline=cfg.get("baseline"))
    print(tables["md"])
    return tables
