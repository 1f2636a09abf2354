"""Every verb's entry: ``advseg-<verb>`` console scripts and ``python scripts/<verb>.py`` both call these."""

from __future__ import annotations

from .entry import main

# verb (its config in advseg/configs/<verb>.yaml) -> the function it runs
VERBS = {
    "ablate": "advseg.cli.ablate:ablate",
    "check_data": "advseg.cli.check_data:check_data",
    "demo": "advseg.cli.demo:demo",
    "eval": "advseg.evaluation:evaluate",
    "export": "advseg.export:export_cli",
    "gradcam": "advseg.cli.gradcam:run_gradcam",
    "import_data": "advseg.cli.import_data:import_data",
    "monitor": "advseg.cli.monitor:run_monitor",
    "predict": "advseg.cli.predict:predict",
    "pretrain": "advseg.training.pretrain:pretrain",
    "report": "advseg.cli.ablate:report",
    "reposition": "advseg.cli.reposition:run_reposition",
    "selftrain": "advseg.selftrain:selftrain",
    "simulate": "advseg.cli.simulate:simulate",
    "slice_thickness": "advseg.cli.slice_thickness:run_slice_thickness",
    "train": "advseg.training.run:train",
    "tune": "advseg.cli.tune:tune",
}


def run(verb: str) -> None:
    """Run ``verb`` on the command line's overrides."""
    main(verb, VERBS[verb])


def _console(verb: str):
    def entry() -> None:
        run(verb)

    entry.__name__ = verb
    entry.__doc__ = f"advseg-{verb.replace('_', '-')}: {VERBS[verb]} on configs/{verb}.yaml"
    return entry


# one module-level callable per verb, named in pyproject.toml's [project.scripts]
globals().update({v: _console(v) for v in VERBS})
