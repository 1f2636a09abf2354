"""Optuna studies: resume, failures, pruning, and several workers on one storage."""

import csv
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import optuna
import pytest
from conftest import ROOT, compose_cfg, tiny_train_overrides

from advseg.cli.tune import tune
from advseg.jobs.tuning import train_overrides
from advseg.training.module import AdvSegModule


def tune_overrides(out, data_root, *extra):
    train = [o for o in tiny_train_overrides(out / "unused", data_root) if not o.startswith("paths.output_dir")]
    return train + ["debug=fast", f"paths.output_dir={out}", *extra]


def run_tune(out, data_root, *extra):
    over = tune_overrides(out, data_root, *extra)
    return tune(compose_cfg("tune", over), task_overrides=over)


def _rows(out):
    return list(csv.DictReader((out / "trials.csv").open()))


@pytest.mark.slow
def test_study_completes_and_resumes(sim_dataset, tmp_path):
    out = tmp_path / "study"
    r = run_tune(out, sim_dataset, "n_trials=3")
    assert r["n_trials"] == 3 and r["states"]["COMPLETE"] == 3
    first = _rows(out)
    r = run_tune(out, sim_dataset, "n_trials=5")  # the same command with a larger budget continues it
    rows = _rows(out)
    assert r["n_trials"] == 5 and [x["number"] for x in rows] == ["0", "1", "2", "3", "4"]
    assert rows[:3] == first
    assert {"lr_gen", "lr_disc", "data.batch_size", "loss.terms.dice.weight"} <= set(rows[0])
    for f in ("best.yaml", "importance.json", "importance.png", "history.png"):
        assert (out / f).exists(), f
    imp = (out / "importance.json").read_text()
    assert "fANOVA" in imp and "lr_disc" in imp
    best = (out / "best.yaml").read_text()
    assert "# best trial" in best and "generator:" in best
    # Each trial is a normal run folder, with the sampled values in its config.
    run = Path(rows[0]["run_dir"])
    assert (run / "metrics.json").exists() and (run / "config.yaml").exists()


@pytest.mark.slow
def test_a_failing_trial_is_recorded_and_the_study_goes_on(sim_dataset, tmp_path, monkeypatch):
    original = AdvSegModule.training_step

    def poisoned(self, batch, batch_idx):
        run = str(self.trainer.default_root_dir)
        if run.endswith("trial_0001"):
            batch = dict(batch, image=batch["image"] * float("nan"))
        return original(self, batch, batch_idx)

    monkeypatch.setattr(AdvSegModule, "training_step", poisoned)
    out = tmp_path / "nan"
    r = run_tune(out, sim_dataset, "n_trials=3")
    rows = _rows(out)
    assert [x["state"] for x in rows] == ["COMPLETE", "FAIL", "COMPLETE"]
    assert "NonFiniteLossError" in rows[1]["reason"] and "is nan" in rows[1]["reason"]
    assert r["states"]["FAIL"] == 1


@pytest.mark.slow
def test_pruning_callback_reports_every_epoch(sim_dataset, tmp_path):
    out = tmp_path / "pruned"
    run_tune(out, sim_dataset, "n_trials=3", "pruner.name=median", "pruner.n_startup_trials=1",
             "pruner.n_warmup_steps=0", "sampler.name=tpe", "phases.supervised_epochs=2", "phases.adversarial_epochs=3")
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(out / "study.journal")))
    study = optuna.load_study(study_name="paper", storage=storage)
    finished = [t for t in study.trials if t.state in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)]
    assert len(finished) == 3
    complete = [t for t in finished if t.state == optuna.trial.TrialState.COMPLETE]
    assert complete  # the startup trial is never pruned
    # every epoch of the judged (adversarial) phase is reported, counted from its start; none of phase 1
    for t in complete:
        assert sorted(t.intermediate_values) == [0, 1, 2]
    for t in finished:
        steps = sorted(t.intermediate_values)
        assert steps == list(range(len(steps))) and 1 <= len(steps) <= 3


def test_tune_keys_are_not_forwarded_to_training():
    got = train_overrides(["experiment=quickstart", "n_trials=5", "storage=sqlite:///x.db", "sampler.seed=3",
                           "paths.output_dir=/x", "data.batch_size=4", "hparams_search=paper"])
    assert got == ["experiment=quickstart", "data.batch_size=4"]


def _workers(out, data_root, storage, budget, n=2):
    over = tune_overrides(out, data_root, f"n_trials={budget}", f"storage={storage}")
    create = subprocess.run([sys.executable, "scripts/tune.py", *over, "create_only=true"], cwd=ROOT,
                            capture_output=True, text=True, timeout=300)
    assert create.returncode == 0, create.stderr[-2000:]
    procs = [subprocess.Popen([sys.executable, "scripts/tune.py", *over, f"worker_id={k}"], cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for k in range(n)]
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err[-2000:]
    study = optuna.load_study(study_name="paper", storage=storage if "://" in storage else None)
    return study


def _check_budget(study, budget):
    counted = [t for t in study.trials if t.user_attrs.get("fail_reason") != "over budget"]
    assert len(counted) == budget and all(t.state == optuna.trial.TrialState.COMPLETE for t in counted)
    params = [tuple(sorted(t.params.items())) for t in counted]
    assert len(set(params)) == budget  # no duplicated trials
    assert len({t.user_attrs["run_dir"] for t in counted}) == budget


@pytest.mark.slow
def test_two_workers_share_a_sqlite_study(sim_dataset, tmp_path):
    out = tmp_path / "sqlite"
    out.mkdir()
    storage = f"sqlite:///{out / 'study.db'}"
    study = _workers(out, sim_dataset, storage, budget=4)
    _check_budget(study, 4)


def _pg_bin(name):
    for p in sorted(Path("/usr/lib/postgresql").glob(f"*/bin/{name}"), reverse=True):
        return str(p)
    return shutil.which(name)


@pytest.fixture
def postgres():
    """A throw-away PostgreSQL server on 127.0.0.1 (Debian's postgresql package; .ci/run installs it)."""
    initdb, pg_ctl = _pg_bin("initdb"), _pg_bin("pg_ctl")
    if not initdb or not pg_ctl:
        if os.environ.get("CI"):
            pytest.fail("PostgreSQL server binaries not found; .ci/run installs Debian's postgresql package")
        pytest.skip("PostgreSQL server binaries not installed")
    base = Path(tempfile.mkdtemp(prefix="advseg-pg-"))  # pytest's tmp_path is private to root
    os.chmod(base, 0o755)
    data = base / "pgdata"
    data.mkdir()
    run_as = []
    if os.geteuid() == 0:  # the server refuses to run as root
        shutil.chown(data, "postgres")
        run_as = ["runuser", "-u", "postgres", "--"]
    subprocess.run(run_as + [initdb, "-D", str(data), "-U", "advseg", "--auth=trust"], check=True, capture_output=True)
    port = 55432 + os.getpid() % 1000
    log = data / "server.log"
    subprocess.run(run_as + [pg_ctl, "-D", str(data), "-l", str(log), "-w", "-o",
                             f"-p {port} -k {data} -c listen_addresses=127.0.0.1", "start"], check=True, capture_output=True)
    try:
        for _ in range(50):
            if subprocess.run(["psql", "-h", "127.0.0.1", "-p", str(port), "-U", "advseg", "-d", "postgres", "-c",
                               "create database optuna"], capture_output=True).returncode == 0:
                break
            time.sleep(0.2)
        yield f"postgresql://advseg@127.0.0.1:{port}/optuna"
    finally:
        subprocess.run(run_as + [pg_ctl, "-D", str(data), "-m", "fast", "stop"], capture_output=True)
        shutil.rmtree(base, ignore_errors=True)


@pytest.mark.slow
def test_two_workers_share_a_postgresql_study(sim_dataset, tmp_path, postgres):
    out = tmp_path / "pg"
    out.mkdir()
    study = _workers(out, sim_dataset, postgres, budget=4)
    _check_budget(study, 4)


def test_pruning_reports_only_the_judged_phase():
    from types import SimpleNamespace

    import optuna

    from advseg.tune.pruning import PhasePruning, judged_phase

    assert judged_phase(0) == "supervised" and judged_phase(3) == "adversarial"
    study = optuna.create_study(direction="maximize", pruner=optuna.pruners.NopPruner())
    trial = study.ask()
    cb = PhasePruning(trial, "val/iou")
    module = SimpleNamespace(supervised_epochs=2, adversarial_epochs=2, phase="supervised")
    for epoch, phase, iou in ((0, "supervised", 0.1), (1, "supervised", 0.2), (2, "adversarial", 0.3),
                              (3, "adversarial", 0.4)):
        module.phase = phase
        cb.on_validation_end(SimpleNamespace(sanity_checking=False, current_epoch=epoch,
                                             callback_metrics={"val/iou": iou}), module)
    frozen = study.trials[0]
    assert frozen.intermediate_values == {0: 0.3, 1: 0.4}  # phase-2 epochs only, counted from its start
    # A pruner that prunes everything stops the trial in phase 2, never in phase 1.
    always = optuna.create_study(pruner=optuna.pruners.ThresholdPruner(lower=1.0))
    t = always.ask()
    cb = PhasePruning(t, "val/iou")
    module.phase = "supervised"
    cb.on_validation_end(SimpleNamespace(sanity_checking=False, current_epoch=0, callback_metrics={"val/iou": 0.1}),
                         module)
    module.phase = "adversarial"
    with pytest.raises(optuna.TrialPruned, match="epoch 0 of the adversarial phase"):
        cb.on_validation_end(SimpleNamespace(sanity_checking=False, current_epoch=2,
                                             callback_metrics={"val/iou": 0.1}), module)


def test_report_of_trials_that_all_score_the_same_has_no_importance(tmp_path):
    """fANOVA cannot split equal values (optuna raises 'zero total variance'): the report says so instead."""
    from advseg.tune.study import parse_space, write_report

    space = parse_space({"lr": {"type": "float", "low": 1e-4, "high": 1e-2, "log": True}})
    study = optuna.create_study(direction="maximize", sampler=optuna.samplers.RandomSampler(seed=0))
    study.optimize(lambda t: 0.0 * t.suggest_float("lr", 1e-4, 1e-2, log=True), n_trials=3)
    report = write_report(study, tmp_path, space)
    assert report["importance"] is None and "all 3 complete trials scored 0.0" in report["importance_note"]
    assert not (tmp_path / "importance.json").exists() and (tmp_path / "trials.csv").is_file()
    study.optimize(lambda t: t.suggest_float("lr", 1e-4, 1e-2, log=True), n_trials=3)
    assert set(write_report(study, tmp_path, space)["importance"]["importances"]) == {"lr"}
