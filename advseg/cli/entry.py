"""The one entry point of every verb: compose once (bad overrides: one line, exit 2), run as a Hydra job, report errors.

``scripts/<verb>.py`` and the ``advseg-<verb>`` console scripts call :func:`advseg.cli.console.run` (the verb table).
"""

from __future__ import annotations

import importlib
import logging
import sys
from pathlib import Path
from typing import Any

from ..config import CONFIG_DIR
from ..folders import missing_folders, remove_empty
from ..jobs.schemas import register_schemas

EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_JOBS_FAILED = 2, 130, 1
# Checks a verb's composed config gets before its (heavy) module is imported: bad settings are one
# line within seconds, not after Lightning and torch have loaded. The verb checks again itself.
LIGHT_CHECKS = {"train": "advseg.training.validate:validate_train_config"}


class BadInput(Exception):
    """A user-facing failure: the message is the one line printed, the exit status is 2."""


def bad_input_types() -> tuple[type[BaseException], ...]:
    """The exceptions that mean bad input (a file, key, URL, checkpoint or value), not a bug."""
    from omegaconf.errors import OmegaConfBaseException

    from ..training.errors import NonFiniteLossError

    # ValueError covers ConfigError, DatasetError and CheckpointError; OSError every file error.
    return (BadInput, NonFiniteLossError, OmegaConfBaseException, ValueError, KeyError, OSError)


def one_line(e: BaseException) -> str:
    text = str(e).strip() or type(e).__name__
    if isinstance(e, KeyError) and text.startswith(("'", '"')):
        text = text[1:-1]
    return " ".join(text.split())


def compose_run(config_name: str, overrides: list[str]) -> tuple[Any, Any]:
    """Hydra's app and the verb's composed config (its ``hydra`` node included), composed once.

    A bad override or value is one line and exit 2, not Hydra's page. Hydra's own ``main`` composes twice more
    (once for the run mode, once for the run), about 0.2 s each on a 2-core CPU; :func:`main` runs the job on
    this one config instead.
    """
    from hydra._internal.hydra import Hydra
    from hydra._internal.utils import create_automatic_config_search_path
    from hydra.errors import HydraException
    from hydra.types import RunMode
    from omegaconf.errors import OmegaConfBaseException

    try:
        app = Hydra.create_main_hydra2(task_name=config_name,
                                       config_search_path=create_automatic_config_search_path(None, None, str(CONFIG_DIR)))
        cfg = app.compose_config(config_name, overrides=overrides, run_mode=RunMode.RUN)
    except (HydraException, OmegaConfBaseException, ValueError) as e:
        cause = e.__cause__ or e.__context__
        detail = f": {one_line(cause).split(' full_key:')[0]}" if cause is not None and str(cause) not in str(e) else ""
        msg = (one_line(e) + detail).replace(" Set the environment variable HYDRA_FULL_ERROR=1 for a complete stack trace.", "")
        print(f"error: {msg}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    return app, cfg


def precheck(config_name: str, cfg: Any) -> list[Path]:
    """The verb's light checks on its composed config (bad settings: one line, exit 2, before the heavy imports).

    Returns the output folder and those of its parents that do not exist yet (Hydra creates them before
    the verb runs), absolute, the folder first; empty when it exists.
    """
    if config_name in LIGHT_CHECKS:
        module, _, name = LIGHT_CHECKS[config_name].partition(":")
        try:
            getattr(importlib.import_module(module), name)(cfg)
        except ValueError as e:  # ConfigError: the key and the value
            print(f"error: {one_line(e)}", file=sys.stderr)
            sys.exit(EXIT_BAD_INPUT)
    try:
        out = Path(str(cfg.paths.output_dir))
    except Exception:  # no paths node, or an unresolvable one: nothing to tidy
        return []
    if out.exists():
        return []
    problem = _cannot_create(out)
    if problem:
        print(f"error: paths.output_dir={out}: cannot be created ({problem})", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    return missing_folders(out)


def _cannot_create(folder: Path) -> str | None:
    """Why ``folder`` (missing) cannot be made, or ``None``: tried for real, then undone, so Hydra
    fails on nothing of its own (a read-only or missing mount, a file where a folder must be)."""
    missing = missing_folders(folder)
    for i, p in enumerate(reversed(missing)):  # the outermost first
        try:
            p.mkdir()
        except OSError as e:
            remove_empty(missing[len(missing) - i:])  # what was made before this one, leaf first
            return f"{e.strerror or type(e).__name__}: {e.filename or p}"
    remove_empty(missing)
    return None


def made_by_hydra(missing: list[Path]) -> list[Path]:
    """The folders Hydra made for this run: its output folder and the parents :func:`precheck` found missing.

    Hydra resolves ``${now:...}`` again, so its folder may name a later second than the precheck's.
    """
    if not missing:
        return []
    from hydra.core.hydra_config import HydraConfig

    try:
        actual = Path(HydraConfig.get().runtime.output_dir).absolute()
    except ValueError:  # no Hydra run (a verb called from Python): the precheck's folder is the one
        actual = missing[0]
    gone = set(missing)
    return [actual, *(p for p in actual.parents if p in gone)]


def run_verb(target: str, cfg: Any, created: list[Path] | None = None) -> Any:
    """Run ``module:function`` on the config; bad input exits 2 with one line; Ctrl-C exits 130."""
    logging.getLogger("lightning.pytorch").propagate = False  # Lightning prints its own lines
    from ..jobs.launcher import JobsFailed

    module, _, name = target.partition(":")
    fn = getattr(importlib.import_module(module), name)
    try:
        return fn(cfg)
    except KeyboardInterrupt:
        from ..training.interrupt import interrupted_message

        remove_empty(created or [])  # a run's checkpoints keep its folder
        print(interrupted_message(cfg), file=sys.stderr)
        sys.exit(EXIT_INTERRUPTED)
    except JobsFailed as e:  # not bad input: the jobs ran and some failed; each is listed with its log
        print(f"error: {e}", file=sys.stderr)
        sys.exit(EXIT_JOBS_FAILED)
    except bad_input_types() as e:
        remove_empty(created or [])
        print(f"error: {one_line(e)}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)


def _clear_hydra() -> None:
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()


def run_composed(app: Any, config_name: str, cfg: Any, target: str, missing: list[Path]) -> Any:
    """Run ``target`` as Hydra's ``main`` runs a job (logging, output folder, ``HydraConfig``, callbacks), on ``cfg``."""
    from hydra._internal.callbacks import Callbacks
    from hydra.core.utils import configure_log, run_job
    from hydra.types import HydraContext, RunMode

    configure_log(cfg.hydra.hydra_logging, cfg.hydra.verbose)
    cfg.hydra.mode = RunMode.RUN
    callbacks = Callbacks(cfg)
    callbacks.on_run_start(config=cfg, config_name=config_name)
    ret = run_job(hydra_context=HydraContext(config_loader=app.config_loader, callbacks=callbacks),
                  task_function=lambda task_cfg: run_verb(target, task_cfg, made_by_hydra(missing)),
                  config=cfg, job_dir_key="hydra.run.dir", job_subdir_key=None)
    callbacks.on_run_end(config=cfg, config_name=config_name, job_return=ret)
    return ret.return_value  # raises the verb's exception, as Hydra's main does


def main(config_name: str, target: str) -> None:
    """Compose ``configs/<config_name>.yaml`` from the command line and run ``target`` on it."""
    register_schemas()
    args = sys.argv[1:]
    if not any(a.startswith("-") for a in args):
        from hydra.types import RunMode

        try:  # Hydra's global state is cleared on every way out (exit 2 included), so main can run again in-process
            app, cfg = compose_run(config_name, args)
            if cfg.hydra.mode != RunMode.MULTIRUN:  # a config that asks for a multirun gets Hydra's own sweep
                run_composed(app, config_name, cfg, target, precheck(config_name, cfg))
                return
        finally:
            _clear_hydra()

    import hydra

    @hydra.main(config_path=str(CONFIG_DIR), config_name=config_name, version_base="1.3")  # --cfg, --multirun, ...
    def _main(cfg):
        return run_verb(target, cfg)

    _main.__wrapped__.__module__ = config_name  # Hydra names the job (and its --help) after this module: the verb
    _main()
