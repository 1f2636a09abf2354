"""Structured configs and ``_target_`` instantiation: optimizers, schedulers, callbacks, loggers."""

import pytest
import torch
from conftest import compose_cfg, tiny_train_overrides
from hydra.errors import ConfigCompositionException

from advseg.config import ConfigError
from advseg.training.optim import build_optimizer, build_scheduler
from advseg.training.run import build_callbacks, train


def _params():
    return [torch.nn.Parameter(torch.zeros(3))]


def test_any_torch_optimizer_by_target():
    opt = build_optimizer({"_target_": "torch.optim.AdamW", "lr": 1e-3, "weight_decay": 0.01}, _params(), "optim.x")
    assert isinstance(opt, torch.optim.AdamW) and opt.param_groups[0]["weight_decay"] == 0.01
    with pytest.raises(ConfigError, match="optim.x._target_=torch.optim.Nope"):
        build_optimizer({"_target_": "torch.optim.Nope", "lr": 1e-3}, _params(), "optim.x")
    with pytest.raises(ConfigError, match="not a torch.optim optimizer"):
        build_optimizer({"_target_": "torch.nn.Linear"}, _params(), "optim.x")


def test_scheduler_defaults_follow_the_phase():
    opt = torch.optim.SGD(_params(), lr=1.0)
    cos = build_scheduler({"_target_": "torch.optim.lr_scheduler.CosineAnnealingLR"}, opt, 4, 10, "s")
    assert cos.T_max == 4
    for _ in range(4):
        opt.step()
        cos.step()
    assert opt.param_groups[0]["lr"] == pytest.approx(0.0, abs=1e-12)  # annealed to eta_min over the phase
    opt = torch.optim.SGD(_params(), lr=0.1)
    one = build_scheduler({"_target_": "torch.optim.lr_scheduler.OneCycleLR"}, opt, 3, 5, "s")
    assert one.total_steps == 15
    const = build_scheduler(None, opt, 3, 5, "s")
    const.step()
    assert isinstance(const, torch.optim.lr_scheduler.LambdaLR)


def test_callbacks_group_instantiates_each_node():
    cfg = compose_cfg("train", ["callbacks=[early_stopping,lr_monitor]", "monitor=val/dice"])
    cbs = build_callbacks(cfg)
    from lightning.pytorch.callbacks import EarlyStopping, LearningRateMonitor

    assert [type(c) for c in cbs] == [EarlyStopping, LearningRateMonitor]
    assert cbs[0].monitor == "val/dice"


def test_structured_configs_type_check_overrides():
    with pytest.raises(ConfigCompositionException):
        compose_cfg("reposition", ["noise.tracking_mm=abc"])
    with pytest.raises(ConfigCompositionException):
        compose_cfg("train", ["sim.needle.no_such_field=1"])
    cfg = compose_cfg("reposition", ["noise.tracking_mm=0.5", "search.step_mm=1"])
    assert cfg.noise.tracking_mm == 0.5 and cfg.search.step_mm == 1.0 and cfg.noise.calibration_mm == 0.2


def test_registering_the_schemas_loads_only_the_config_modules():
    """Every verb registers the structured configs first: that loads their dataclasses, not the renderer,
    the trials or scipy (0.4 s of start-up), and the packages still export their names on first use."""
    import subprocess
    import sys

    code = ("import sys\nfrom advseg.jobs.schemas import register_schemas\nregister_schemas()\n"
            "print([m for m in ('advseg.robot.trial', 'advseg.sim.render', 'advseg.robot.frames', 'scipy.spatial') "
            "if m in sys.modules])\n"
            "import advseg.sim as sim, advseg.robot as robot\n"
            "from advseg.robot.trial import NoiseConfig\n"
            "print(sim.Renderer.__module__, robot.eq6.__module__, 'Renderer' in dir(sim), NoiseConfig.__module__)\n"
            "try:\n    sim.no_such_name\nexcept AttributeError as e:\n    print('AttributeError', e)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    lines = proc.stdout.splitlines()
    assert lines[0] == "[]"
    assert lines[1] == "advseg.sim.render advseg.robot.reposition True advseg.robot.config"
    assert lines[2] == "AttributeError module 'advseg.sim' has no attribute 'no_such_name'"


def test_adamw_onecycle_and_csv_logger_train(sim_dataset, tmp_path):
    out = tmp_path / "run"
    cfg = compose_cfg("train", tiny_train_overrides(out, sim_dataset) + [
        "debug=fast", "optim.supervised._target_=torch.optim.AdamW", "optim.generator._target_=torch.optim.AdamW",
        "scheduler=onecycle", "logger=csv"])
    train(cfg)
    ckpt = torch.load(out / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    assert ckpt["hyper_parameters"]["optim"]["supervised"]["_target_"] == "torch.optim.AdamW"
    groups = [st["param_groups"][0] for st in ckpt["optimizer_states"]]
    assert [g["decoupled_weight_decay"] for g in groups] == [True, True, False]  # AdamW, AdamW, Adam (D)
    assert ckpt["lr_schedulers"][0]["total_steps"] == 1  # one batch x one epoch of phase 1
    text = (out / "csv" / "metrics.csv").read_text()
    assert "val/iou" in text.splitlines()[0]


AWKWARD = ["U-Net Dice", "u net: dice's", "x,y=z]", "back\\slash", "ends\\", "q\\'x", "plain/path-1.2", "a b'',c"]


@pytest.mark.parametrize("text", AWKWARD)
def test_values_set_after_composition_need_no_escaping(text, tmp_path):
    from advseg.config import compose_config

    path = tmp_path / f"run {text}"
    cfg = compose_config("train", ["experiment=quickstart"], {"run_name": text, "paths.output_dir": path})
    assert cfg.run_name == text and cfg.paths.output_dir == str(path)
    assert cfg.generator.encoder == compose_config("train", ["experiment=quickstart"]).generator.encoder


@pytest.mark.parametrize("text", AWKWARD)
def test_a_recorded_override_reads_back_as_its_value(text):
    from advseg.config import as_override, compose_config

    assert compose_config("train", [as_override("run_name", text)]).run_name == text
