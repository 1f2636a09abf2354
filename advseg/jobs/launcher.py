"""Where the jobs of a suite or a study run: here, as local subprocesses, or as SLURM jobs (submitit).

``launcher=local`` runs each job in this process, one after another. ``launcher=submitit_local``
and ``launcher=slurm`` submit each job through submitit (real processes, real job files under
``launcher.folder``) with at most ``launcher.max_parallel`` at a time, and wait for them.

Each job's record folder (a run folder for a suite) gets ``launch.json`` from the launcher (job
id, cluster, log paths) and ``job.json`` from the job itself (pid, host, state, times, error), so a
later launcher can tell a job that is still running (not submitted twice) from one that died.
"""

from __future__ import annotations

import os
import socket
import subprocess
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from ..jsonio import read_json_or_none, write_json

LAUNCHERS = ("local", "submitit_local", "slurm")
LAUNCH_FILE, JOB_FILE = "launch.json", "job.json"


class JobsFailed(RuntimeError):
    """Some jobs failed; the message lists each with its log file and how to resubmit it."""


@dataclass
class LauncherConfig:
    name: str = "local"
    max_parallel: int = 2
    timeout_min: float = 720.0
    partition: str | None = None
    gpus_per_job: int = 0
    cpus_per_job: int | None = None
    mem_gb: float | None = None
    nodes: int = 1
    tasks_per_node: int = 1      # one task per GPU for trainer=ddp (Lightning reads the SLURM environment)
    folder: str | None = None    # submitit's job files and logs; default: <output>/jobs
    poll_s: float = 5.0
    setup: list[str] = field(default_factory=list)  # shell lines run before each job (module load ...)
    slurm_additional_parameters: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> "LauncherConfig":
        d = dict(d or {})
        unknown = sorted(set(d) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(f"launcher: unknown key(s) {unknown}")
        lc = cls(**d)
        if isinstance(lc.setup, str) or not isinstance(lc.setup, Sequence) or not all(isinstance(x, str) for x in lc.setup):
            raise ValueError(f"launcher.setup={lc.setup!r}: must be a list of shell lines, e.g. ['module load cuda']")
        if not isinstance(lc.slurm_additional_parameters, Mapping):
            raise ValueError(f"launcher.slurm_additional_parameters={lc.slurm_additional_parameters!r}: must be a mapping")
        if lc.name not in LAUNCHERS:
            raise ValueError(f"launcher.name={lc.name!r}: must be one of {LAUNCHERS}")
        if int(lc.max_parallel) < 1:
            raise ValueError(f"launcher.max_parallel={lc.max_parallel}: must be at least 1")
        if float(lc.timeout_min) <= 0:
            raise ValueError(f"launcher.timeout_min={lc.timeout_min}: must be positive")
        return lc


@dataclass
class Task:
    """One job: a name, the folder that records it, and what to call there."""

    name: str
    record: Path
    fn: Callable[..., Any]
    args: tuple = ()


def global_rank() -> int:
    """This process's rank in a multi-task job (SLURM or torch.distributed); 0 otherwise."""
    for var in ("RANK", "SLURM_PROCID"):
        if os.environ.get(var, "").isdigit():
            return int(os.environ[var])
    return 0


def job_entry(fn: Callable[..., Any], args: tuple, record: str) -> Any:
    """What a submitted job runs: ``fn(*args)``, with its state in ``job.json`` (written by rank 0)."""
    from .schemas import register_schemas

    register_schemas()  # a fresh job process composes configs that use the structured schemas
    path = Path(record) / JOB_FILE
    rank0 = global_rank() == 0
    info = {"state": "running", "pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
    if rank0:
        write_json(path, info)
    try:
        result = fn(*args)
    except BaseException as e:
        if rank0:
            write_json(path, {**info, "state": "failed", "finished": time.time(),
                              "error": " ".join(f"{type(e).__name__}: {e}".split())[:500]})
        raise
    if rank0:
        write_json(path, {**info, "state": "done", "finished": time.time()})
    return result


def _pid_alive(pid: Any) -> bool:
    try:
        os.kill(int(pid), 0)
    except (OSError, ValueError, TypeError):
        return False
    return True


def is_alive(record: Path) -> bool:
    """Whether the job recorded in the folder is still queued or running (here or on SLURM)."""
    job, launch = read_json_or_none(Path(record) / JOB_FILE), read_json_or_none(Path(record) / LAUNCH_FILE)
    if launch is None or (job is not None and job.get("state") in ("done", "failed")):
        return False
    if launch.get("cluster") == "slurm":
        try:
            out = subprocess.run(["squeue", "-h", "-j", str(launch["job_id"])], capture_output=True, text=True,
                                 timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            return False
        return bool(out.stdout.strip())
    if launch.get("host") != socket.gethostname():
        return False
    pids = [launch.get("job_id")] + ([job.get("pid")] if job else [])
    return any(_pid_alive(p) for p in pids if p is not None)


def make_executor(lc: LauncherConfig, folder: Path):
    import submitit

    cluster = "local" if lc.name == "submitit_local" else "slurm"
    ex = submitit.AutoExecutor(folder=str(folder), cluster=cluster)
    params: dict[str, Any] = {"timeout_min": int(max(1, round(float(lc.timeout_min)))), "nodes": int(lc.nodes),
                              "tasks_per_node": int(lc.tasks_per_node), "gpus_per_node": int(lc.gpus_per_job)}
    if lc.cpus_per_job:
        params["cpus_per_task"] = int(lc.cpus_per_job)
    if lc.mem_gb:
        params["mem_gb"] = float(lc.mem_gb)
    if cluster == "slurm":
        if lc.partition:
            params["slurm_partition"] = lc.partition
        if lc.setup:
            params["slurm_setup"] = list(lc.setup)
        if lc.slurm_additional_parameters:
            params["slurm_additional_parameters"] = dict(lc.slurm_additional_parameters)
    elif lc.setup:
        params["local_setup"] = list(lc.setup)
    ex.update_parameters(**params)
    return ex, cluster


def run_tasks(tasks: list[Task], lc: LauncherConfig, folder: Path, log: Callable[[str], None] = print) -> dict:
    """Run every task; returns ``{"done": [...], "failed": [{"name", "error", "log"}]}`` in task order."""
    done: list[str] = []
    failed: list[dict[str, str]] = []
    if lc.name == "local":
        for t in tasks:
            job_entry(t.fn, t.args, str(t.record))
            done.append(t.name)
        return {"done": done, "failed": failed}
    ex, cluster = make_executor(lc, folder)
    pending, running = list(tasks), {}
    while pending or running:
        while pending and len(running) < int(lc.max_parallel):
            t = pending.pop(0)
            t.record.mkdir(parents=True, exist_ok=True)
            (t.record / JOB_FILE).unlink(missing_ok=True)
            job = ex.submit(job_entry, t.fn, t.args, str(t.record))
            write_json(t.record / LAUNCH_FILE, {"job_id": str(job.job_id), "cluster": cluster,
                                                "host": socket.gethostname(), "submitted": time.time(),
                                                "stdout": str(job.paths.stdout), "stderr": str(job.paths.stderr)})
            log(f"submitted {t.name}: job {job.job_id} ({cluster}), log {job.paths.stdout}")
            running[t.name] = (t, job)
        for name, (t, job) in list(running.items()):
            if not job.done():
                continue
            del running[name]
            try:
                job.result()
                done.append(name)
                log(f"finished {name}")
            except Exception as e:  # the job's own exception, or submitit's report of a killed job
                reason = " ".join(str(e).split())[-300:] or type(e).__name__
                failed.append({"name": name, "error": reason, "log": str(job.paths.stderr)})
                log(f"FAILED {name}: {reason[-160:]} (log {job.paths.stderr})")
        if running:
            time.sleep(float(lc.poll_s))
    order = {t.name: k for k, t in enumerate(tasks)}  # finish order is a race; the report is not
    return {"done": sorted(done, key=order.__getitem__), "failed": sorted(failed, key=lambda f: order[f["name"]])}
