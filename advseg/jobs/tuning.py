"""Optuna studies whose trials are ordinary training runs, run here or as worker jobs through a launcher
(``scripts/tune.py`` adapts its config to :func:`run_tune`)."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from ..config import as_override, check_number, compose_config, strip_overrides, to_dict
from ..training.validate import validate_train_config
from ..tune.study import (
    make_pruner,
    make_sampler,
    open_study,
    parse_space,
    run_worker,
    storage_for,
    write_report,
)
from .launcher import JobsFailed, LauncherConfig, Task, run_tasks

# Keys of tune.yaml that are not training overrides.
TUNE_KEYS = ("n_trials", "study_name", "storage", "sampler", "pruner", "worker_id", "timeout_s", "create_only",
             "hparams_search", "task_name", "paths.output_dir", "launcher", "n_workers")
LAUNCH_KEYS = ("launcher", "n_workers", "worker_id")


def train_overrides(task_overrides: list[str]) -> list[str]:
    """The command line minus tune's own keys: what every trial's training config starts from."""
    return strip_overrides(task_overrides, TUNE_KEYS)


class StudyFailed(ValueError):
    """Every trial of a study failed (bad input, exit 2: the trials' training config is at fault)."""


def run_tune(cfg: DictConfig, task_overrides: list[str]) -> dict:
    """The study of ``tune.yaml``'s config; ``task_overrides``: the command line (its training part starts
    every trial)."""
    import optuna

    check_number("n_trials", cfg.n_trials, low=1, integer=True)
    check_number("worker_id", cfg.worker_id, low=0, integer=True)
    check_number("timeout_s", cfg.get("timeout_s"), low=0.0, low_open=True, optional=True)
    check_number("n_workers", cfg.get("n_workers", 1), low=1, integer=True)
    out = Path(cfg.paths.output_dir)
    # Every trial starts from these overrides: a bad one is refused before the study is created.
    validate_train_config(compose_config("train", train_overrides(task_overrides), {"paths.output_dir": out}))
    out.mkdir(parents=True, exist_ok=True)
    hs = to_dict(cfg.hparams_search)
    space = parse_space(hs["params"])
    worker = int(cfg.worker_id)
    sampler = make_sampler(cfg.sampler.name, int(cfg.sampler.seed) + worker)
    study = open_study(str(cfg.study_name), storage_for(cfg.storage, out), hs.get("direction", "maximize"), sampler,
                       make_pruner(to_dict(cfg.pruner)))
    if cfg.get("create_only"):
        print(f"study '{study.study_name}' ready at {cfg.storage or out / 'study.journal'}")
        return {"created": study.study_name}
    lc = LauncherConfig.from_dict(to_dict(cfg.get("launcher")))
    if lc.name != "local":
        return launch_workers(cfg, lc, task_overrides, study, space, out)
    base = train_overrides(task_overrides)
    monitor = hs.get("monitor", "val/iou")

    def objective(trial: optuna.Trial, sampled: list[str]) -> float:
        from ..training.run import train
        from ..tune.pruning import PhasePruning

        run_dir = out / "trials" / f"trial_{trial.number:04d}"
        trial.set_user_attr("run_dir", str(run_dir))
        overrides = base + sampled
        tcfg = compose_config("train", overrides, {"paths.output_dir": run_dir, "monitor": monitor})
        callbacks = [] if cfg.pruner.name in ("none", None) else [PhasePruning(trial, monitor)]
        return train(tcfg, overrides=[*overrides, as_override("paths.output_dir", run_dir), as_override("monitor", monitor)],
                     extra_callbacks=callbacks)

    ran = run_worker(study, space, int(cfg.n_trials), objective, cfg.get("timeout_s"))
    report = write_report(study, out, space)
    report["ran_by_this_worker"] = ran
    print(f"study '{study.study_name}': {report['n_trials']} trials {report['states']}; best {report.get('best')}")
    if report["n_trials"] and not report["states"].get("COMPLETE") and not report["states"].get("PRUNED"):
        failed = [t for t in study.get_trials(deepcopy=False) if t.user_attrs.get("fail_reason")]
        first = failed[0].user_attrs["fail_reason"] if failed else "unknown"
        raise StudyFailed(f"study '{study.study_name}': all {report['n_trials']} trials failed (first: {first}); "
                       f"see {out / 'trials.csv'}")
    return report


def tune_worker(overrides: list[str], worker_id: int) -> dict:
    """One worker job of a launched study: the same command with its own ``worker_id``, run here."""
    over = [*overrides, f"worker_id={worker_id}"]
    return run_tune(compose_config("tune", [*over, "launcher=local"]), task_overrides=over)


def launch_workers(cfg: DictConfig, lc, task_overrides: list[str], study, space, out: Path) -> dict:
    """``n_workers`` worker jobs through the launcher on the study just created; the report when all end."""
    n = int(cfg.get("n_workers", 1))
    base = strip_overrides(task_overrides, LAUNCH_KEYS)
    tasks = [Task(f"worker{k}", out / "workers" / f"worker{k}", tune_worker, (base, k)) for k in range(int(n))]
    result = run_tasks(tasks, lc, Path(lc.folder or out / "jobs"))
    report = write_report(study, out, space)
    report["workers"] = result
    print(f"study '{study.study_name}': {report['n_trials']} trials {report['states']} from {n} worker job(s)")
    if result["failed"]:
        raise JobsFailed("worker job(s) failed:\n  " + "\n  ".join(f"{f['name']}: {f['error'][-200:]} (log: {f['log']})"
                                                                    for f in result["failed"]))
    return report
