"""The package installs as a package: configs and suites are package data, each verb a console script."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from advseg.cli.console import VERBS
from advseg.config import CONFIG_DIR, SUITE_DIR

ROOT = Path(__file__).resolve().parents[1]


def test_every_verb_has_its_config_script_and_console_entry():
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts == {f"advseg-{v.replace('_', '-')}": f"advseg.cli.console:{v}" for v in VERBS}
    for verb in VERBS:
        assert (CONFIG_DIR / f"{verb}.yaml").is_file(), verb
        assert f'run("{verb}")' in (ROOT / "scripts" / f"{verb}.py").read_text(), verb
    assert {p.stem for p in SUITE_DIR.glob("*.yaml")} >= {"table1", "table1_quick"}


@pytest.mark.slow  # about a minute: pip builds and installs the package
def test_a_non_editable_install_runs_its_console_scripts_from_another_folder(tmp_path):
    import shutil

    # Built from a copy of the sources: pip's in-tree build would write build/ into the repository.
    src, site = tmp_path / "src", tmp_path / "site"
    top = {".git", ".venv", "outputs", "data", "build", "benchmarks", "experiments", "notebooks", "tests"}
    shutil.copytree(ROOT, src, symlinks=True, ignore=lambda d, names: [
        n for n in names if (Path(d) == ROOT and n in top) or n.endswith((".egg-info", ".data", ".onnx"))])
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--target",
                    str(site), str(src)], check=True, capture_output=True, timeout=600)
    env = {**os.environ, "PYTHONPATH": str(site), "NO_ALBUMENTATIONS_UPDATE": "1"}
    where = subprocess.run([sys.executable, "-c", "import advseg.config as c; print(c.CONFIG_DIR)"], cwd=tmp_path,
                           env=env, capture_output=True, text=True, check=True).stdout.strip()
    assert Path(where) == site / "advseg" / "configs"
    for verb in ("train", "eval"):
        proc = subprocess.run([str(site / "bin" / f"advseg-{verb}"), "--help"], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert "== Configuration groups ==" in proc.stdout
    assert (site / "advseg" / "configs" / "suites" / "table1_quick.yaml").is_file()


def test_a_verb_composes_its_config_once_and_runs_as_a_hydra_job(tmp_path, monkeypatch):
    """One composition per command (Hydra's own ``main`` adds two, about 0.2 s each), and the job still gets
    what Hydra gives it: its output folder made, ``HydraConfig`` set, the config without its ``hydra`` node."""
    import types

    from hydra._internal.config_loader_impl import ConfigLoaderImpl
    from hydra.core.hydra_config import HydraConfig

    from advseg.cli.entry import main

    loads = []
    original = ConfigLoaderImpl.load_configuration
    monkeypatch.setattr(ConfigLoaderImpl, "load_configuration",
                        lambda self, *a, **k: loads.append(1) or original(self, *a, **k))
    seen = {}

    def job(cfg):
        seen.update(src=cfg.src, hydra_node="hydra" in cfg, folder=Path(HydraConfig.get().runtime.output_dir),
                    overrides=list(HydraConfig.get().overrides.task))
        assert seen["folder"].is_dir()
        return 7

    monkeypatch.setitem(sys.modules, "advseg_test_job", types.SimpleNamespace(job=job))
    out = tmp_path / "a" / "run"
    monkeypatch.setattr(sys, "argv", ["predict.py", "src=clip.mp4", f"paths.output_dir={out}"])
    main("predict", "advseg_test_job:job")
    assert len(loads) == 1
    assert seen == {"src": "clip.mp4", "hydra_node": False, "folder": out,
                    "overrides": ["src=clip.mp4", f"paths.output_dir={out}"]}
    # a bad value is still one line and exit 2, with nothing composed twice and no folder made
    loads.clear()
    monkeypatch.setattr(sys, "argv", ["predict.py", "nope=1", f"paths.output_dir={tmp_path / 'b'}"])
    with pytest.raises(SystemExit) as stop:
        main("predict", "advseg_test_job:job")
    assert stop.value.code == 2 and len(loads) == 1 and not (tmp_path / "b").exists()
    # and Hydra's global state was cleared on that way out: the next command runs in the same process
    monkeypatch.setattr(sys, "argv", ["predict.py", "src=again.mp4", f"paths.output_dir={out}"])
    main("predict", "advseg_test_job:job")
    assert seen["src"] == "again.mp4"


def test_hydra_flags_still_reach_hydra_and_name_the_verb():
    """``--help`` and ``--cfg`` go to Hydra's own ``main``; its job (and help) is named after the verb."""
    env = {**os.environ, "NO_ALBUMENTATIONS_UPDATE": "1"}
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "predict.py"), "--help"], capture_output=True,
                         text=True, env=env, timeout=120)
    assert out.returncode == 0 and out.stdout.startswith("predict is powered by Hydra."), out.stdout[:200]
    out = subprocess.run([sys.executable, str(ROOT / "scripts" / "predict.py"), "--cfg", "hydra", "src=clip.mp4"],
                         capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0 and "name: predict" in out.stdout and "- src=clip.mp4" in out.stdout, out.stdout[-400:]
