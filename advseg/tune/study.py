"""Optuna studies over Hydra-composed training runs (paper Section II-C: six hyperparameters).

Optuna is driven directly (not through the Hydra Optuna sweeper, whose stable release pins
Optuna 2, cannot prune and aborts a sweep on a NaN). Each trial composes the ``train`` config
with the user's overrides plus the sampled values and trains into its own run folder.

- Storage: a journal file in the output folder by default (resumable: re-running continues the
  study; its lock works on a shared filesystem, so cluster workers can share it), or any SQLAlchemy URL (``storage=postgresql://...``) for many workers on many machines.
- Workers: each uses ``sampler.seed + worker_id``; ``n_trials`` is a budget for the whole study,
  checked before and after each ``ask`` (a trial asked past the budget by a racing worker is
  closed at once as FAIL with the reason "over budget", not run, and left out of the report).
- A trial that raises (a NaN loss, an error) is recorded as FAIL with its reason; pruned trials
  as PRUNED; the study goes on.
"""

from __future__ import annotations

import csv
import math
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import optuna
from optuna.trial import TrialState

from ..jsonio import write_json

OVER_BUDGET = "over budget"
FINISHED = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL)


@dataclass
class Param:
    name: str
    type: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: list | None = None
    targets: list[str] | None = None  # config keys that receive the value (default: the name)

    def suggest(self, trial: optuna.Trial):
        if self.type == "float":
            return trial.suggest_float(self.name, float(self.low), float(self.high), log=bool(self.log))
        if self.type == "int":
            return trial.suggest_int(self.name, int(self.low), int(self.high), log=bool(self.log))
        if self.type == "categorical":
            return trial.suggest_categorical(self.name, list(self.choices))
        raise ValueError(f"hparams_search.params.{self.name}.type must be float, int or categorical, got '{self.type}'")

    def overrides(self, value) -> list[str]:
        return [f"{key}={value}" for key in (self.targets or [self.name])]


def parse_space(params: dict[str, dict]) -> list[Param]:
    out = []
    for name, spec in params.items():
        try:
            out.append(Param(name=name, **spec))
        except TypeError as e:
            raise ValueError(f"hparams_search.params.{name}: {e}") from None
    return out


def make_sampler(name: str, seed: int) -> optuna.samplers.BaseSampler:
    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if name == "tpe":
        return optuna.samplers.TPESampler(seed=seed)
    raise ValueError(f"sampler.name must be random or tpe, got '{name}'")


def make_pruner(cfg: dict) -> optuna.pruners.BasePruner:
    name = cfg.get("name", "none")
    if name in ("none", None):
        return optuna.pruners.NopPruner()
    if name == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=int(cfg.get("n_startup_trials", 3)),
                                           n_warmup_steps=int(cfg.get("n_warmup_steps", 1)))
    if name == "halving":
        return optuna.pruners.SuccessiveHalvingPruner(min_resource=int(cfg.get("min_resource", 1)),
                                                      reduction_factor=int(cfg.get("reduction_factor", 3)))
    raise ValueError(f"pruner.name must be none, median or halving, got '{name}'")


def storage_for(storage: str | None, out: Path):
    """The study's storage: a journal file in ``out`` by default, else an SQLAlchemy URL."""
    if storage:
        return storage
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend, JournalFileOpenLock

    out.mkdir(parents=True, exist_ok=True)
    path = str(out / "study.journal")
    # An open(O_EXCL) lock file works on shared (NFS) filesystems, where cluster workers meet.
    return JournalStorage(JournalFileBackend(path, lock_obj=JournalFileOpenLock(path)))


class StorageError(ValueError):
    """The study's storage cannot be opened; the message names the URL."""


def open_storage(storage):
    """An RDB storage for a URL (checked once, so a bad URL is one line, not a retry loop), or the journal."""
    if not isinstance(storage, str):
        return storage
    from optuna.storages import RDBStorage

    try:
        return RDBStorage(storage)
    except Exception as e:  # SQLAlchemy / driver errors: unparsable URL, unwritable path, unreachable server
        text = " ".join(str(e).split()) or type(e).__name__
        raise StorageError(f"storage={storage}: cannot be opened ({text[:200]})") from None


def open_study(name: str, storage, direction: str, sampler, pruner) -> optuna.Study:
    """Create the study or attach to it (several workers may race to create it)."""
    storage = open_storage(storage)
    for attempt in range(5):
        try:
            return optuna.create_study(study_name=name, storage=storage, direction=direction, sampler=sampler,
                                       pruner=pruner, load_if_exists=True)
        except Exception:  # a concurrent creator won: load it
            if attempt == 4:
                raise
            time.sleep(0.5 * (attempt + 1))
    raise RuntimeError("unreachable")


def _counted(study: optuna.Study) -> int:
    return sum(1 for t in study.get_trials(deepcopy=False)
               if t.user_attrs.get("fail_reason") != OVER_BUDGET)


def run_worker(study: optuna.Study, space: list[Param], budget: int, objective: Callable[[optuna.Trial, list[str]], float],
               timeout_s: float | None = None) -> int:
    """Ask/tell loop until the study holds ``budget`` trials; returns how many this worker ran."""
    ran, t0 = 0, time.time()
    while _counted(study) < budget:
        if timeout_s is not None and time.time() - t0 > timeout_s:
            break
        trial = study.ask()
        if not _within_budget(study, trial.number, budget):
            trial.set_user_attr("fail_reason", OVER_BUDGET)
            study.tell(trial, state=TrialState.FAIL)
            break
        overrides = [o for p in space for o in p.overrides(p.suggest(trial))]
        t = time.time()
        try:
            value = objective(trial, overrides)
            trial.set_user_attr("duration_s", time.time() - t)
            if value is None or not math.isfinite(value):
                trial.set_user_attr("fail_reason", f"objective is {value}")
                study.tell(trial, state=TrialState.FAIL)
            else:
                study.tell(trial, value)
        except optuna.TrialPruned as e:
            trial.set_user_attr("duration_s", time.time() - t)
            trial.set_user_attr("pruned_reason", str(e) or "pruned")
            study.tell(trial, state=TrialState.PRUNED)
        except Exception as e:  # recorded, and the study goes on
            trial.set_user_attr("duration_s", time.time() - t)
            trial.set_user_attr("fail_reason", f"{type(e).__name__}: {e}")
            trial.set_user_attr("traceback", traceback.format_exc()[-2000:])
            study.tell(trial, state=TrialState.FAIL)
        ran += 1
    return ran


def _within_budget(study: optuna.Study, number: int, budget: int) -> bool:
    """A trial runs when fewer than ``budget`` counted trials precede it by number.

    Workers that ask at the same time agree: the lower number runs, the higher is over budget.
    """
    earlier = sum(1 for t in study.get_trials(deepcopy=False)
                  if t.number < number and t.user_attrs.get("fail_reason") != OVER_BUDGET)
    return earlier < budget


def write_report(study: optuna.Study, out: Path, space: list[Param]) -> dict[str, Any]:
    """``trials.csv``, ``best.yaml``, ``importance.json`` (+ plot) and ``history.png``."""
    out.mkdir(parents=True, exist_ok=True)
    trials = [t for t in study.get_trials() if t.user_attrs.get("fail_reason") != OVER_BUDGET]
    names = [p.name for p in space]
    with (out / "trials.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["number", *names, "value", "state", "duration_s", "reason", "run_dir"])
        for t in trials:
            reason = t.user_attrs.get("fail_reason") or t.user_attrs.get("pruned_reason", "")
            w.writerow([t.number, *[t.params.get(n, "") for n in names], "" if t.value is None else t.value,
                        t.state.name, t.user_attrs.get("duration_s", ""), reason, t.user_attrs.get("run_dir", "")])
    done = [t for t in trials if t.state == TrialState.COMPLETE]
    report: dict[str, Any] = {"n_trials": len(trials), "states": {s.name: sum(t.state == s for t in trials)
                                                                    for s in FINISHED}}
    if done:
        best = study.best_trial
        report["best"] = {"number": best.number, "value": best.value, "params": best.params,
                          "run_dir": best.user_attrs.get("run_dir")}
        src = Path(best.user_attrs.get("run_dir", "")) / "config.yaml"
        if src.exists():
            (out / "best.yaml").write_text(f"# best trial {best.number}, value {best.value}\n" + src.read_text())
    if len(done) >= 2 and len({t.value for t in done}) > 1:  # fANOVA has nothing to explain in equal values
        evaluator = optuna.importance.FanovaImportanceEvaluator(seed=0)
        imp = optuna.importance.get_param_importances(study, evaluator=evaluator)
        report["importance"] = {"evaluator": "fANOVA (optuna.importance.FanovaImportanceEvaluator, seed 0)",
                                "n_complete_trials": len(done), "importances": imp}
        write_json(out / "importance.json", report["importance"])
    elif len(done) >= 2:
        report["importance"] = None
        report["importance_note"] = f"all {len(done)} complete trials scored {done[0].value}: no importance to estimate"
    _plots(trials, report.get("importance"), out)
    write_json(out / "report.json", report)
    return report


def _plots(trials, importance, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [t for t in trials if t.state == TrialState.COMPLETE]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    if done:
        xs = [t.number for t in done]
        ys = [t.value for t in done]
        best = [max(ys[: i + 1]) for i in range(len(ys))]
        ax.scatter(xs, ys, s=12, label="trial")
        ax.step(xs, best, where="post", color="C1", label="best so far")
        ax.legend()
    ax.set_xlabel("trial")
    ax.set_ylabel("objective")
    fig.tight_layout()
    fig.savefig(out / "history.png", dpi=120)
    plt.close(fig)
    if importance:
        imp = importance["importances"]
        fig, ax = plt.subplots(figsize=(6, 3))
        ax.barh(list(imp)[::-1], list(imp.values())[::-1])
        ax.set_xlabel("fANOVA importance")
        fig.tight_layout()
        fig.savefig(out / "importance.png", dpi=120)
        plt.close(fig)
