"""adapt=bn: batch-norm statistics re-estimated on the target's own frames, and nothing else."""

import json

import numpy as np
import pytest
import torch
from torch import nn

from advseg.adaptation import reestimate_batchnorm, spread, spread_stream
from tests.conftest import compose_cfg


def _net(seed: int = 0) -> nn.Module:
    torch.manual_seed(seed)
    return nn.Sequential(nn.Conv2d(1, 4, 3, padding=1), nn.BatchNorm2d(4), nn.ReLU(),
                         nn.Conv2d(4, 3, 3, padding=1), nn.BatchNorm2d(3)).eval()


def test_only_running_statistics_change_and_they_are_the_targets_own():
    net = _net()
    x = torch.rand(16, 1, 20, 20) * 3 + 2  # a shifted, scaled input domain
    before = {k: v.clone() for k, v in net.state_dict().items()}
    assert reestimate_batchnorm(net, [x]) == 16
    after = net.state_dict()
    stats = ("running_mean", "running_var", "num_batches_tracked")
    for k, v in before.items():
        if k.endswith(stats):
            continue
        assert torch.equal(v, after[k]), k  # weights, biases, BN affine parameters untouched
    assert not torch.allclose(before["1.running_mean"], after["1.running_mean"])
    with torch.no_grad():
        f = net[0](x)
    assert torch.allclose(after["1.running_mean"], f.mean((0, 2, 3)), atol=1e-5)
    assert torch.allclose(after["1.running_var"], f.var((0, 2, 3), unbiased=True), atol=1e-4)
    assert not net.training and all(not m.training for m in net.modules())
    assert net[1].momentum == 0.1  # the layer's own momentum is restored


def test_result_does_not_depend_on_the_source_statistics():
    a, b = _net(), _net()
    with torch.no_grad():
        b[1].running_mean.fill_(7.0)
        b[4].running_var.fill_(0.01)
    x = torch.rand(8, 1, 16, 16)
    reestimate_batchnorm(a, [x])
    reestimate_batchnorm(b, [x])
    y = torch.rand(2, 1, 16, 16)
    with torch.no_grad():
        assert torch.allclose(a(y), b(y), atol=1e-6)


def test_a_network_without_batch_norm_or_frames_is_refused():
    with pytest.raises(ValueError, match="no batch-norm layer"):
        reestimate_batchnorm(nn.Conv2d(1, 1, 3), [torch.rand(1, 1, 8, 8)])
    with pytest.raises(ValueError, match="no frames"):
        reestimate_batchnorm(_net(), [])


@pytest.mark.parametrize("length", [0, 5, 64, 65, 100, 449])
def test_spread_stream_is_even_and_bounded(length):
    kept = spread_stream(iter(range(length)), 64)
    assert len(kept) <= 64 and (len(kept) == length if length <= 64 else len(kept) > 32)
    steps = set(np.diff(kept).tolist())
    assert len(steps) <= 1  # one stride throughout
    assert spread(list(range(length)), 64) == (list(range(length)) if length <= 64 else
                                              [int(i) for i in np.linspace(0, length - 1, 64).round()])


def test_eval_adapt_bn_on_a_checkpoint(tiny_run, sim_dataset, tmp_path):
    from advseg.evaluation import evaluate
    from advseg.inference import Segmenter

    ckpt = tiny_run / "checkpoints" / "best.ckpt"
    common = [f"ckpt_path={ckpt}", f"data.root={sim_dataset}", "data.split=val", "n_overlays=0"]
    plain = evaluate(compose_cfg("eval", common + [f"paths.output_dir={tmp_path / 'plain'}"]))
    adapted = evaluate(compose_cfg("eval", common + [f"paths.output_dir={tmp_path / 'bn'}", "adapt=bn",
                                                      "adapt_frames=4"]))
    assert plain["source"]["adapt"] == "none" and plain["source"]["adapted_frames"] == 0
    assert adapted["source"]["adapt"] == "bn" and adapted["source"]["adapted_frames"] == 4
    assert json.loads((tmp_path / "bn" / "metrics.json").read_text())["source"]["adapted_frames"] == 4
    # The adapted network's statistics are those of the scored frames, not the checkpoint's.
    seg = Segmenter.from_checkpoint(ckpt)
    bn = next(m for m in seg.generator.modules() if isinstance(m, nn.BatchNorm2d))
    saved = bn.running_mean.clone()
    from advseg.data.format import read_png
    frames = [read_png(p) for p in sorted((sim_dataset / "images").glob("*.png"))[:6]]
    seg.adapt_batchnorm(frames)
    assert seg.adapted_frames == 6 and not torch.allclose(saved, bn.running_mean)
    with pytest.raises(ValueError, match="adapt=bn adapts a network"):
        evaluate(compose_cfg("eval", [f"predictions_dir={sim_dataset / 'masks'}", f"data.root={sim_dataset}",
                                      f"paths.output_dir={tmp_path / 'p'}", "adapt=bn"]))
    with pytest.raises(ValueError, match="adapt='nope'"):
        evaluate(compose_cfg("eval", common + [f"paths.output_dir={tmp_path / 'x'}", "adapt=nope"]))
    assert not (tmp_path / "x").exists()


def test_predict_adapt_bn_equals_eval_adapt_bn_on_the_same_frames(tmp_path, tiny_run, sim_dataset):
    """predict.py adapt=bn streams the recording's frames into the statistics; with every frame used,
    its masks equal eval.py adapt=bn's frame by frame (same statistics, same network)."""
    import csv

    from advseg.cli.predict import predict
    from advseg.evaluation import evaluate

    ckpt = tiny_run / "checkpoints" / "last.ckpt"
    n = len(list((sim_dataset / "images").glob("*.png")))
    sp = json.loads((sim_dataset / "dataset.json").read_text())["pixel_spacing_mm"]
    common = [f"ckpt_path={ckpt}", "threshold=0.3", "adapt=bn", f"adapt_frames={n + 10}"]
    evaluate(compose_cfg("eval", common + [f"data.root={sim_dataset}", f"paths.output_dir={tmp_path / 'ev'}",
                                           "allow_train_frames=true", "n_overlays=0"]))
    summary = predict(compose_cfg("predict", common + [f"src={sim_dataset / 'images'}", "format=folder",
                                                       f"pixel_spacing_mm=[{sp[0]},{sp[1]}]", "video=false",
                                                       f"paths.output_dir={tmp_path / 'pr'}"]))
    assert summary["adapt"] == "bn" and summary["adapted_frames"] == n
    ev = list(csv.DictReader((tmp_path / "ev" / "per_image.csv").open()))
    pr = list(csv.DictReader((tmp_path / "pr" / "needle.csv").open()))
    assert len(ev) == len(pr) == n
    for e, p in zip(ev, pr):
        assert bool(int(p["found"])) == (e.get("pred_tip_row", "") != "")
        if int(p["found"]):
            assert float(p["tip_row"]) == pytest.approx(float(e["pred_tip_row"]), abs=1e-6)
