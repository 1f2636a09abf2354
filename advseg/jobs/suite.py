"""Ablation suites (Table I): a suite file's rows x seeds, each one job that trains and evaluates a run.

Every (row, seed) is one job: train (or resume) into ``runs/<row>_seed<k>``, then evaluate its
``best.ckpt`` (the rule ``checkpoint.select``: phase 2 for AdvSeg rows) on the suite's test data.
A run folder is recognised as done by ``run_key.json``: the hash of the run's resolved config and
the code version. A changed config or code moves the old folder to ``stale/`` and reruns.
Jobs run here (``launcher=local``) or as submitit jobs (``submitit_local``, ``slurm``).
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ..config import SUITE_DIR, as_override, compose_config
from ..jsonio import write_json
from ..report.table import write_report
from .launcher import JobsFailed, LauncherConfig, Task, is_alive, run_tasks


def load_suite(name: str) -> dict:
    """The suite file, checked: every problem is listed in one message naming the file and the row."""
    path = Path(name) if Path(name).suffix in (".yaml", ".yml") else SUITE_DIR / f"{name}.yaml"
    if not path.exists():
        raise FileNotFoundError(f"suite '{name}': no file {path}")
    try:
        suite = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{path}: not valid YAML ({' '.join(str(e).split())[:160]})") from None
    if not isinstance(suite, dict):
        raise ValueError(f"{path}: must be a mapping with 'runs' (a list of rows) and 'seeds', got {type(suite).__name__}")
    problems = [f"missing '{key}'" for key in ("runs", "seeds") if key not in suite]
    runs = suite.get("runs", [])
    if not isinstance(runs, list):
        problems.append(f"'runs' must be a list of rows with 'name' and 'experiment', got {runs!r}")
        runs = []
    seeds = suite.get("seeds", [])
    if not (isinstance(seeds, list) and seeds and all(isinstance(v, int) and not isinstance(v, bool) for v in seeds)):
        problems.append(f"'seeds' must be a non-empty list of integers, got {seeds!r}")
    folders: dict[str, str] = {}
    for i, r in enumerate(runs):
        if not isinstance(r, dict) or not isinstance(r.get("name"), str) or "experiment" not in r:
            problems.append(f"runs[{i}] needs 'name' (text) and 'experiment'")
            continue
        key = slug(r["name"])
        if key in folders:
            problems.append(f"runs[{i}] '{r['name']}' and '{folders[key]}' both map to the run folder '{key}'")
        folders.setdefault(key, r["name"])
    if problems:
        raise ValueError(f"{path}: " + "; ".join(problems))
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


@dataclass
class Job:
    """One (row, seed) of a suite: what to train, where, and how to score it."""

    row: str
    seed: int
    run: Path
    train_overrides: list[str]  # the suite's and the user's command-line text
    test_root: Path = Path()
    allow_train_frames: bool = False
    key: dict[str, str] = field(default_factory=dict)

    def train_values(self) -> dict:
        """The keys the suite sets itself, as values (a row name or path needs no escaping)."""
        return {"seed": self.seed, "run_name": self.row, "paths.output_dir": self.run}

    @property
    def name(self) -> str:
        return self.run.name


def plan_jobs(out: Path, suite: dict, user: list[str], test_root: Path, only: Sequence[str] = ()) -> list[Job]:
    """The suite's jobs in table order (``only``: these rows or run folders), each with its run key
    (config hash + code version)."""
    from ..training.runkey import code_version, run_key

    only, code = set(only), code_version()
    jobs = []
    for row in suite["runs"]:
        for seed in suite["seeds"]:
            run = out / "runs" / f"{slug(row['name'])}_seed{seed}"
            if only and not only & {row["name"], slug(row["name"]), run.name}:
                continue
            over = [f"experiment={row['experiment']}", *suite.get("common", []), *row.get("overrides", []), *user]
            job = Job(row["name"], int(seed), run, over, test_root, bool(suite["test_data"].get("allow_train_frames")))
            job.key = run_key(compose_config("train", over, job.train_values()), code)
            jobs.append(job)
    return jobs


def prepare_job(job: Job) -> str:
    """Before a job runs (in the launching process): its state; a stale folder moves to ``stale/``,
    a folder to (re)train gets this job's ``run_key.json``."""
    from ..training.runkey import MISSING, RUNNING, STALE, retire, run_state, write_key

    state = run_state(job.run, job.key)
    if state == STALE:
        retire(job.run, job.run.parent.parent / "stale")
        state = MISSING
    if state in (MISSING, RUNNING):
        write_key(job.run, job.key)
    return state


def execute_job(job: Job) -> str:
    """Train (resuming from ``last.ckpt`` when a killed run left one) and evaluate; in the job's process."""
    from ..evaluation import EvalRequest, evaluate
    from ..training.run import train
    from .launcher import global_rank

    if not (job.run / "metrics.json").is_file():
        values = job.train_values()
        last = job.run / "checkpoints" / "last.ckpt"
        if last.exists():
            values["ckpt_path"] = last
        # the keys set as values are recorded with the overrides (meta.json), as the command line would have them
        train(compose_config("train", job.train_overrides, values),
              overrides=[*job.train_overrides, *(as_override(k, v) for k, v in values.items())])
    if global_rank() == 0:  # one evaluation per job, also under trainer=ddp
        evaluate(EvalRequest(job.test_root, job.run / "eval", ckpt_path=job.run / "checkpoints" / "best.ckpt",
                             n_overlays=0, allow_train_frames=job.allow_train_frames))
    return str(job.run)


def write_suite_report(out: Path, report_dir: Path, suite: dict, user: list[str], test_root: Path, counts: dict) -> dict:
    """Table I from the evaluated runs under ``out/runs`` into ``report_dir``, with ``settings.json``."""
    from ..provenance import git_commit

    tables = write_report(out / "runs", report_dir, order=[r["name"] for r in suite["runs"]],
                          baseline=suite.get("baseline"), plot_rows=suite.get("plot_rows"))
    runs = sorted(p for p in (out / "runs").glob("*") if (p / "meta.json").exists())
    commits = {p.name: json.loads((p / "meta.json").read_text()).get("git_commit") for p in runs}
    settings = {"suite": suite["path"], "git_commit": git_commit(), "seeds": suite["seeds"],
                "common": suite.get("common", []), "user_overrides": user, "test_data": str(test_root),
                **counts, "run_commits": commits, "commits": sorted(set(commits.values()) - {None}),
                "run_keys": {p.name: json.loads((p / "run_key.json").read_text())
                             for p in runs if (p / "run_key.json").exists()}}
    write_json(report_dir / "settings.json", settings)
    print(tables["md"])
    return tables


def run_suite(suite: dict, out: Path, user: list[str], launcher: LauncherConfig, data_dir: Path, sim: dict,
              only: Sequence[str] = (), report_dir: Path | None = None, report_only: bool = False) -> dict:
    """Every (row, seed) of ``suite`` (from :func:`load_suite`) as a job through ``launcher``; Table I once
    every job is evaluated. ``user``: training overrides for every row."""
    from ..training.runkey import EVALUATED, run_state

    test_root = _ensure_test_data(suite, data_dir, sim)
    jobs = plan_jobs(out, suite, user, test_root, only)
    done, skipped, elsewhere, tasks = [], [], [], []
    if not report_only:
        for job in jobs:
            if run_state(job.run, job.key) == EVALUATED:
                skipped.append(str(job.run))
            elif is_alive(job.run):  # submitted by another launcher and still queued or running
                elsewhere.append(str(job.run))
            elif prepare_job(job) != EVALUATED:
                tasks.append(Task(job.name, job.run, execute_job, (job,)))
        result = run_tasks(tasks, launcher, Path(launcher.folder or out / "jobs"))
        done = [str(out / "runs" / n) for n in result["done"]]
        if result["failed"] or elsewhere:
            lines = [f"{f['name']}: {f['error'][-200:]} (log: {f['log']})" for f in result["failed"]]
            lines += [f"{Path(r).name}: still running under another launcher" for r in elsewhere]
            names = ",".join(f["name"] for f in result["failed"])
            raise JobsFailed(f"{len(result['failed'])} job(s) failed, {len(elsewhere)} still running; no table "
                             f"written (report_only=true writes one from what is done):\n  " + "\n  ".join(lines)
                             + (f"\nresubmit the failed ones alone: scripts/ablate.py suite={suite['path']} "
                                f"only=[{names}] (same launcher and overrides)" if names else ""))
    tables = write_suite_report(out, report_dir or out, suite, user, test_root,
                                {"runs_trained_or_evaluated": len(done), "runs_skipped": len(skipped),
                                 "launcher": launcher.name})
    return {"done": done, "skipped": skipped, "tables": tables, "jobs": jobs}

