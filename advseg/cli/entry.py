"""The one entry point of every verb: compose (bad overrides: one line, exit 2), run, report errors.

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


def precheck(config_name: str, overrides: list[str]) -> list[Path]:
    """Compose once with the compose API so that a bad override is one line and exit 2, not Hydra's page.

    Returns the output folder and those of its parents that do not exist yet (Hydra creates them before
    the verb runs), absolute, the folder first; empty when it exists.
    """
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    try:
        with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
            cfg = compose(config_name, overrides=overrides)
    except (HydraException, OmegaConfBaseException, ValueError) as e:
        cause = e.__cause__ or e.__context__
        detail = f": {one_line(cause).split(' full_key:')[0]}" if cause is not None and str(cause) not in str(e) else ""
        msg = (one_line(e) + detail).replace(" Set the environment variable HYDRA_FULL_ERROR=1 for a complete stack trace.", "")
        print(f"error: {msg}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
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


def main(config_name: str, target: str) -> None:
    """Compose ``configs/<config_name>.yaml`` from the command line and run ``target`` on it."""
    import hydra

    register_schemas()
    args = sys.argv[1:]
    missing: list[Path] = []
    if not any(a.startswith("-") for a in args):  # --cfg, --multirun, ...: Hydra's own handling
        missing = precheck(config_name, args)

    @hydra.main(config_path=str(CONFIG_DIR), config_name=config_name, version_base="1.3")
    def _main(cfg):
        return run_verb(target, cfg, made_by_hydra(missing))

    _main()
