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
