"""Suites and studies as submitit jobs: real subprocesses and job files (submitit's local executor)."""

import csv
import json
import os
import signal
import threading
import time
from pathlib import Path

import optuna
import pytest
import yaml
from conftest import compose_cfg, tiny_suite, tiny_train_overrides

from advseg.cli.ablate import ablate
from advseg.cli.tune import tune
from advseg.jobs.launcher import (
    JOB_FILE,
    LAUNCH_FILE,
    JobsFailed,
    LauncherConfig,
    is_alive,
)


def _suite(tmp_path: Path, sim_dataset: Path) -> Path:
    path = tmp_path / "tiny3.yaml"
    path.write_text(yaml.safe_dump(tiny_suite(tmp_path, sim_dataset, seeds=(0, 1))))
    return path


def _table(folder: Path) -> dict[str, dict[str, str]]:
    """table.csv by method, timing columns left out (they differ from run to run)."""
    rows = csv.DictReader((folder / "table.csv").read_text().splitlines())
    return {r["method"]: {k: v for k, v in r.items() if not k.startswith("time_ms")} for r in rows}


def _max_overlap(intervals: list[tuple[float, float]]) -> int:
    events = sorted([(a, 1) for a, _ in intervals] + [(b, -1) for _, b in intervals])
    best = cur = 0
    for _, d in events:
        cur += d
        best = max(best, cur)
    return best


@pytest.mark.slow
def test_suite_as_six_jobs_two_at_a_time_one_killed_and_resubmitted(sim_dataset, tmp_path):
    path = _suite(tmp_path, sim_dataset)
    seq_over = [f"suite={path}", f"paths.output_dir={tmp_path / 'seq'}"]
    ablate(compose_cfg("ablate", seq_over), task_overrides=seq_over)

    out = tmp_path / "par"
    over = [f"suite={path}", f"paths.output_dir={out}", "launcher=submitit_local", "launcher.max_parallel=2",
            "launcher.poll_s=0.5", "launcher.timeout_min=30"]
    killed: dict[str, object] = {}

    def kill_the_first_running_job():
        deadline = time.time() + 240
        while time.time() < deadline and not killed:
            for job_file in sorted((out / "runs").glob(f"*/{JOB_FILE}")):
                info = json.loads(job_file.read_text() or "{}")
                if info.get("state") == "running":
                    os.kill(int(info["pid"]), signal.SIGKILL)  # as a node failure or an OOM kill would
                    killed.update(name=job_file.parent.name, pid=info["pid"])
                    return
            time.sleep(0.2)

    killer = threading.Thread(target=kill_the_first_running_job)
    killer.start()
    with pytest.raises(JobsFailed) as failure:
        ablate(compose_cfg("ablate", over), task_overrides=over)
    killer.join()
    name = killed["name"]
    message = str(failure.value)
    assert f"{name}:" in message and "log: " in message and f"only=[{name}]" in message
    assert not (out / "table.md").exists()  # no table until every job is done
    runs = sorted((out / "runs").iterdir())
    assert len(runs) == 6 and all((r / LAUNCH_FILE).is_file() for r in runs)
    assert not is_alive(out / "runs" / name)  # dead: it will be submitted again
    # At most two jobs ran at a time (the jobs' own start and end times).
    spans = [(j["started"], j["finished"]) for j in (json.loads((r / JOB_FILE).read_text()) for r in runs)
             if j["state"] == "done"]
    assert len(spans) == 5 and _max_overlap(spans) <= 2
    launch = json.loads((out / "runs" / name / LAUNCH_FILE).read_text())
    assert Path(launch["stderr"]).is_file() and launch["cluster"] == "local"

    # The same command again submits the killed job alone, then writes the table.
    again = ablate(compose_cfg("ablate", over), task_overrides=over)
    assert [Path(d).name for d in again["done"]] == [name] and len(again["skipped"]) == 5
    seq, par = _table(tmp_path / "seq"), _table(out)
    assert seq.keys() == par.keys()
    for method in seq:
        for key, value in seq[method].items():
            if key in ("commit",):
                continue
            try:
                assert float(par[method][key]) == pytest.approx(float(value), rel=1e-4, abs=1e-6), (method, key)
            except ValueError:
                assert par[method][key] == value, (method, key)


@pytest.mark.slow
def test_two_worker_jobs_share_one_journal_study(sim_dataset, tmp_path):
    out = tmp_path / "study"
    train = [o for o in tiny_train_overrides(out / "unused", sim_dataset) if not o.startswith("paths.output_dir")]
    over = train + ["debug=fast", f"paths.output_dir={out}", "n_trials=4", "launcher=submitit_local", "n_workers=2",
                    "launcher.poll_s=0.5", "launcher.timeout_min=30"]
    report = tune(compose_cfg("tune", over), task_overrides=over)
    assert report["workers"]["done"] == ["worker0", "worker1"] and not report["workers"]["failed"]
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(out / "study.journal")))
    study = optuna.load_study(study_name="paper", storage=storage)
    counted = [t for t in study.trials if t.user_attrs.get("fail_reason") != "over budget"]
    assert len(counted) == 4 and all(t.state == optuna.trial.TrialState.COMPLETE for t in counted)
    assert len({t.number for t in counted}) == 4 and len({t.user_attrs["run_dir"] for t in counted}) == 4
    assert len({tuple(sorted(t.params.items())) for t in counted}) == 4  # no duplicated trial
    workers = [json.loads((out / "workers" / f"worker{k}" / JOB_FILE).read_text()) for k in (0, 1)]
    assert all(w["state"] == "done" for w in workers) and workers[0]["pid"] != workers[1]["pid"]


def test_launcher_settings_are_checked():
    with pytest.raises(ValueError, match="launcher.name='pbs'"):
        LauncherConfig.from_dict({"name": "pbs"})
    with pytest.raises(ValueError, match="launcher.max_parallel=0"):
        LauncherConfig.from_dict({"name": "slurm", "max_parallel": 0})
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['gpus'\]"):
        LauncherConfig.from_dict({"name": "slurm", "gpus": 2})
    cfg = compose_cfg("ablate", ["launcher=slurm", "launcher.partition=gpu", "launcher.gpus_per_job=2"])
    lc = LauncherConfig.from_dict(dict(cfg.launcher))
    assert lc.name == "slurm" and lc.partition == "gpu" and lc.gpus_per_job == 2 and lc.max_parallel == 8
