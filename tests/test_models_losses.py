"""Generators, discriminator and the loss zoo: shapes, hand-computed values and gradient flow."""

import math
from pathlib import Path

import numpy as np
import pytest
import segmentation_models_pytorch.losses as smp_losses
import torch

from advseg.losses import (
    ContextualLoss,
    SegmentationLoss,
    cosine_contextual,
    cx_loss,
    discriminator_loss,
    generator_adversarial_loss,
)
from advseg.losses.contextual import VGGFeatures, vgg19_layer_names
from advseg.models import (
    AttentionUnet,
    Discriminator,
    build_generator,
    check_input_size,
    input_multiple,
)
from advseg.models.generators import AttentionGate

ARCHS = ["unet", "attention_unet", "unetplusplus", "deeplabv3plus", "fpn"]


@pytest.mark.parametrize("arch", ARCHS)
def test_every_generator_trains_one_step(arch):
    torch.manual_seed(0)
    g = build_generator(arch, "resnet18")
    x = torch.rand(2, 1, 64, 64)
    y = (torch.rand(2, 1, 64, 64) > 0.95).float()
    out = g(x)
    assert out.shape == (2, 1, 64, 64)
    loss = SegmentationLoss({"dice": {"weight": 1.0}, "bce": {"weight": 1.0}})(out, y)[0]
    opt = torch.optim.Adam(g.parameters(), 1e-3)
    before = [p.detach().clone() for p in g.parameters()]
    loss.backward()
    assert all(p.grad is not None for p in g.parameters() if p.requires_grad)
    opt.step()
    assert sum((a - b).abs().sum() for a, b in zip(before, g.parameters())) > 0


def test_attention_unet_gates_every_skip():
    g = build_generator("attention_unet", "resnet18")
    assert isinstance(g, AttentionUnet)
    gates = [m for m in g.modules() if isinstance(m, AttentionGate)]
    assert len(gates) == 4  # five decoder blocks, the last has no skip
    g.eval()
    for gate in gates:
        gate.last_alpha = None
    x = torch.rand(1, 1, 64, 64)
    with torch.no_grad():
        y = g(x)
    sizes = set()
    for gate in gates:
        a = gate.last_alpha
        assert a is not None, "a gate that the forward pass did not use"
        assert a.shape[1] == 1 and float(a.min()) >= 0 and float(a.max()) <= 1
        assert float(a.std()) > 0  # a coefficient map, not one constant
        sizes.add(tuple(a.shape[2:]))
    assert sizes == {(32, 32), (16, 16), (8, 8), (4, 4)}  # one gate per skip resolution of a 64 px input
    # the gates act on the output: forcing every coefficient to 1 (no gating) changes it
    for gate in gates:
        gate.register_forward_hook(lambda m, inputs, out: inputs[1])
    with torch.no_grad():
        ungated = g(x)
    assert float((ungated - y).abs().max()) > 1e-4


def test_input_multiples_are_checked_with_a_clear_message():
    upp, dlv = build_generator("unetplusplus", "resnet18"), build_generator("deeplabv3plus", "resnet18")
    assert input_multiple(upp) == 32 and input_multiple(dlv) == 16
    with pytest.raises(ValueError, match="multiples of 32, got 80 x 80"):
        check_input_size(upp, (80, 80))
    with pytest.raises(ValueError, match="multiples of 16"):
        check_input_size(dlv, (72, 72))
    check_input_size(dlv, (80, 80))


def test_unknown_arch_and_missing_weight_file_are_named(tmp_path):
    with pytest.raises(ValueError, match="arch='nosuch'"):
        build_generator("nosuch", "resnet18")
    with pytest.raises(FileNotFoundError, match="missing.pth"):
        build_generator("unet", "resnet18", encoder_weights=str(tmp_path / "missing.pth"))


def test_encoder_weights_from_a_local_rgb_file(tmp_path):
    src = build_generator("unet", "resnet18", in_channels=3)
    torch.save(src.encoder.state_dict(), tmp_path / "enc.pth")
    g = build_generator("unet", "resnet18", encoder_weights=str(tmp_path / "enc.pth"))
    w_rgb, w = src.encoder.conv1.weight, g.encoder.conv1.weight
    assert w.shape[1] == 1
    torch.testing.assert_close(w, w_rgb.sum(1, keepdim=True))  # summed over RGB, as smp does
    torch.testing.assert_close(g.encoder.layer4[0].conv1.weight, src.encoder.layer4[0].conv1.weight)


@pytest.mark.parametrize("conditional", [False, True])
def test_discriminator_any_size_and_conditioning(conditional):
    d = Discriminator(conditional=conditional)
    for shape in ((64, 64), (96, 128)):
        m, img = torch.rand(3, 1, *shape), torch.rand(3, 1, *shape)
        assert d(m, img).shape == (3,)
    # Batch norm on every block but the first, LeakyReLU(0.2), strided convs, no pooling layers.
    convs = [m for m in d.features if isinstance(m, torch.nn.Conv2d)]
    assert [c.out_channels for c in convs] == [16, 32, 64, 128] and all(c.stride == (2, 2) for c in convs)
    assert sum(isinstance(m, torch.nn.BatchNorm2d) for m in d.features) == 3
    assert convs[0].in_channels == (2 if conditional else 1)
    if conditional:
        with pytest.raises(ValueError, match="needs the B-mode image"):
            d(torch.rand(1, 1, 64, 64))


def test_discriminator_flatten_head_is_sized_from_input():
    d = Discriminator(head="flatten", input_size=(64, 96))
    assert d.fc.in_features == 128 * 4 * 6
    assert d(torch.rand(2, 1, 64, 96)).shape == (2,)
    with pytest.raises(ValueError, match="head=patch or global"):
        d(torch.rand(2, 1, 64, 64))


def _saturated(mask: torch.Tensor) -> torch.Tensor:
    return torch.where(mask > 0, torch.tensor(30.0), torch.tensor(-30.0))


def test_dice_matches_hand_computation():
    y = torch.zeros(1, 1, 4, 4)
    y[0, 0, 1, :] = 1  # 4 pixels
    p = torch.zeros(1, 1, 4, 4)
    p[0, 0, 1, :2] = 1
    p[0, 0, 2, :2] = 1  # 4 pixels, 2 overlap
    loss = SegmentationLoss({"dice": {"weight": 1.0, "smooth": 0.0}})(_saturated(p), y)[0]
    assert float(loss) == pytest.approx(1 - 2 * 2 / (4 + 4), abs=1e-6)


def test_dice_is_eq1_per_image_and_penalises_false_positives_on_needle_free_frames():
    from advseg.losses.composite import DiceLoss

    y = torch.zeros(2, 1, 6, 6)
    y[0, 0, 2, :4] = 1                              # image 0: a 4-pixel needle
    logits = torch.full((2, 1, 6, 6), -30.0)
    logits[0, 0, 2, :4] = 0.0                       # p = 0.5 on the needle: |P.Y| = 2, |P| = 2, |Y| = 4
    logits[1, 0, :3, :3] = 30.0                     # image 1: needle-free, 9 false-positive pixels
    per = DiceLoss(reduction="none", smooth=0.0)(logits, y)
    assert per.tolist() == pytest.approx([1 - 4 / 6, 1.0], abs=1e-6)
    assert float(DiceLoss(reduction="mean", smooth=0.0)(logits, y)) == pytest.approx((1 / 3 + 1) / 2, abs=1e-6)
    assert float(DiceLoss(reduction="sum", smooth=0.0)(logits, y)) == pytest.approx(1 / 3 + 1, abs=1e-6)
    # Pooled over the batch (smp's way) the 9 false pixels only dilute one Dice: 1 - 4 / 15.
    assert float(DiceLoss(reduction="batch", smooth=0.0)(logits, y)) == pytest.approx(1 - 4 / 15, abs=1e-6)
    smp = smp_losses.DiceLoss(mode="binary", from_logits=True)
    assert float(smp(logits, y)) == pytest.approx(1 - 4 / 15, abs=1e-5)
    assert float(smp(logits[1:], y[1:])) == 0.0     # smp: a needle-free batch full of false positives scores 0
    # With s = 1 the needle-free image scores |P| / (|P| + 1) = 0.9 and shrinks as the false positives do.
    smooth = DiceLoss(reduction="none", smooth=1.0)
    assert smooth(logits, y).tolist() == pytest.approx([1 - 5 / 7, 0.9], abs=1e-6)
    fewer = logits.clone()
    fewer[1, 0, :3, :3] = -30.0
    fewer[1, 0, 0, 0] = 30.0
    assert float(smooth(fewer, y)[1]) == pytest.approx(0.5, abs=1e-6)
    grad_logits = logits.clone().requires_grad_(True)
    smooth(grad_logits, y)[1].backward()
    assert float(grad_logits.grad[1].abs().sum()) > 0  # the false positives get a gradient


def test_dice_reduction_none_is_refused_for_training():
    with pytest.raises(ValueError, match="reduction=none"):
        SegmentationLoss({"dice": {"weight": 1.0, "reduction": "none"}})


def test_bce_and_focal_match_hand_computation():
    logits = torch.tensor([[[[2.0, -1.0], [0.5, -3.0]]]])
    y = torch.tensor([[[[1.0, 0.0], [0.0, 1.0]]]])
    p = torch.sigmoid(logits)
    bce = -(y * p.log() + (1 - y) * (1 - p).log()).mean()
    a, g = 0.75, 2.0
    focal = (-(a * y * (1 - p) ** g * p.log()) - ((1 - a) * (1 - y) * p**g * (1 - p).log())).mean()
    L = SegmentationLoss({"bce": {"weight": 1.0}, "focal": {"weight": 2.0}})
    total, parts = L(logits, y)
    assert float(parts["bce"]) == pytest.approx(float(bce), rel=1e-5)
    assert float(parts["focal"]) == pytest.approx(float(focal), rel=1e-4)
    assert float(total) == pytest.approx(float(bce + 2 * focal), rel=1e-4)


def test_cosine_contextual_by_hand():
    a = torch.tensor([[[[1.0, 0.0]], [[0.0, 1.0]]]])  # N=1, C=2, 1x2
    b = torch.tensor([[[[1.0, 1.0]], [[0.0, 1.0]]]])
    va, vb = a.flatten(), b.flatten()
    expected = 1 - float(va @ vb / (va.norm() * vb.norm()))
    assert float(cosine_contextual(a, b)) == pytest.approx(expected, rel=1e-6)
    assert float(cosine_contextual(a, a)) == pytest.approx(0.0, abs=1e-6)


def test_cx_loss_is_zero_for_identical_and_permuted_features():
    torch.manual_seed(0)
    x = torch.randn(2, 8, 4, 4)
    perm = torch.randperm(16)
    xp = x.flatten(2)[:, :, perm].view_as(x)
    assert float(cx_loss(x, x)) == pytest.approx(0.0, abs=1e-3)
    assert float(cx_loss(xp, x)) == pytest.approx(0.0, abs=1e-3)  # CX ignores where features are
    assert float(cx_loss(torch.randn(2, 8, 4, 4), x)) > 0.5


def test_contextual_loss_on_vgg_features_and_gradient():
    torch.manual_seed(0)
    for variant in ("cosine", "cx"):
        L = ContextualLoss(variant=variant, layers=["relu2_2", "relu3_4"], vgg_weights=None)
        assert L.weights_source == "random"
        y = (torch.rand(2, 1, 32, 32) > 0.9).float()
        logits = torch.randn(2, 1, 32, 32, requires_grad=True)
        loss = L(logits, y)
        loss.backward()
        assert loss > 0 and logits.grad.abs().sum() > 0
        assert float(L(_saturated(y), y)) == pytest.approx(0.0, abs=2e-3)
        assert all(not p.requires_grad for p in L.features.parameters())


def test_contextual_downsample_area_pools_both_masks_before_the_features():
    """downsample=2: the features see 2x2 means of the probabilities and of the truth (a 1-px needle stays, at 0.5)."""
    seen = []

    class Record(torch.nn.Module):
        def forward(self, m):
            seen.append(m.detach().clone())
            return [m.expand(-1, 3, -1, -1)]

    y = torch.zeros(1, 1, 8, 8)
    y[0, 0, :, 3] = 1.0  # a one-pixel-wide line
    logits = torch.full((1, 1, 8, 8), -30.0)
    L = ContextualLoss(features=Record(), downsample=2)
    L(logits, y)
    pred_in, true_in = seen
    assert pred_in.shape == true_in.shape == (1, 1, 4, 4)
    assert torch.allclose(true_in[0, 0, :, 1], torch.full((4,), 0.5)) and float(true_in.sum()) == 2.0
    assert torch.allclose(pred_in, torch.sigmoid(logits)[..., ::2, ::2], atol=1e-12)
    full = ContextualLoss(features=Record())
    seen.clear()
    full(logits, y)
    assert seen[1].shape == (1, 1, 8, 8) and torch.equal(seen[1], y)
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="contextual.downsample"):
            ContextualLoss(features=Record(), downsample=bad)


def test_vgg_weights_missing_says_where_to_put_them(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"vgg_weights=null"):
        VGGFeatures(["relu5_4"], str(tmp_path / "vgg.pth"))
    with pytest.raises(ValueError, match="unknown VGG19 layer"):
        VGGFeatures(["relu9_9"], None)
    assert vgg19_layer_names()[35] == "relu5_4" and len(vgg19_layer_names()) == 37


def test_vgg_weights_from_a_local_file(tmp_path):
    from torchvision.models import vgg19

    torch.manual_seed(1)
    net = vgg19(weights=None)
    torch.save(net.state_dict(), tmp_path / "vgg19.pth")
    f = VGGFeatures(["relu1_2"], str(tmp_path / "vgg19.pth"))
    torch.testing.assert_close(f.net[0].weight, net.features[0].weight)
    assert f.weights_source.endswith("vgg19.pth")


def test_adversarial_terms():
    big = torch.full((4,), 30.0)
    assert float(discriminator_loss(big, -big)) == pytest.approx(0.0, abs=1e-6)
    assert float(discriminator_loss(torch.zeros(4), torch.zeros(4))) == pytest.approx(2 * math.log(2), rel=1e-6)
    assert float(generator_adversarial_loss(torch.zeros(4))) == pytest.approx(math.log(2), rel=1e-6)
    assert float(generator_adversarial_loss(-big)) == pytest.approx(30.0, rel=1e-3)


def test_adversarial_gradient_reaches_the_generator():
    torch.manual_seed(0)
    g, d = build_generator("unet", "resnet18"), Discriminator()
    x = torch.rand(2, 1, 64, 64)
    loss = generator_adversarial_loss(d(torch.sigmoid(g(x))))
    loss.backward()
    assert g.encoder.conv1.weight.grad.abs().sum() > 0


def test_loss_config_errors():
    with pytest.raises(ValueError, match="unknown term"):
        SegmentationLoss({"dyce": {"weight": 1.0}})
    with pytest.raises(ValueError, match="weight 0"):
        SegmentationLoss({"dice": {"weight": 0.0}})
    with pytest.raises(ValueError, match=r"loss.terms.focal: bad parameters"):
        SegmentationLoss({"focal": {"weight": 1.0, "alfa": 0.5}})
    assert "contextual" not in SegmentationLoss({"dice": {"weight": 1}, "contextual": {"weight": 0}}).terms


def test_imagenet_encoder_weights_load_from_the_local_cache_and_name_it_when_missing(tmp_path, monkeypatch):
    """experiment=paper starts from ImageNet weights through smp's own loader; offline it names the folder."""
    import json as _json

    from huggingface_hub import constants
    from safetensors.torch import save_file
    from segmentation_models_pytorch.encoders import get_encoder

    from advseg.models import build_generator
    from advseg.models.generators import imagenet_source

    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path / "hub"))
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    with pytest.raises(FileNotFoundError) as e:
        build_generator(arch="unet", encoder="resnet18", encoder_weights="imagenet")
    src = imagenet_source("resnet18")
    assert src["folder"] in str(e.value) and "smp-hub/resnet18.imagenet" in str(e.value)
    # Fill the cache as huggingface-cli would: the same weights must come back in the generator.
    folder = Path(src["folder"])
    folder.mkdir(parents=True)
    torch.manual_seed(0)
    reference = get_encoder("resnet18", in_channels=3, weights=None)
    save_file({k: v.contiguous() for k, v in reference.state_dict().items()}, str(folder / "model.safetensors"))
    (folder / "config.json").write_text(_json.dumps({"name": "resnet18"}))
    g = build_generator(arch="unet", encoder="resnet18", encoder_weights="imagenet")
    torch.testing.assert_close(g.encoder.layer4[1].conv2.weight, reference.layer4[1].conv2.weight)
    # One input channel: smp sums the RGB filters of the first convolution.
    torch.testing.assert_close(g.encoder.conv1.weight, reference.conv1.weight.sum(1, keepdim=True))


def test_paper_preset_starts_from_imagenet():
    from conftest import compose_cfg

    cfg = compose_cfg("train", ["experiment=paper"])
    assert cfg.generator.encoder_weights == "imagenet" and cfg.discriminator.head == "flatten"


def test_discriminator_heads_and_their_receptive_fields():
    flat = Discriminator(head="flatten", input_size=(64, 96))
    patch = Discriminator(head="patch")
    pooled = Discriminator(head="global")
    assert flat.receptive_field == [64, 96]  # every logit sees the whole mask
    assert patch.receptive_field == pooled.receptive_field == 31  # 1 + 2 (1 + 2 + 4 + 8)
    assert patch(torch.rand(2, 1, 64, 96)).shape == (2, 4, 6)  # one logit per patch
    assert patch.describe()["receptive_field_px"] == 31 and flat.describe()["head"] == "flatten"
    # Patch logits go through the same Eq. (4): the loss is the mean over patches.
    real, fake = torch.zeros(2, 4, 6), torch.zeros(2, 4, 6)
    assert float(discriminator_loss(real, fake)) == pytest.approx(2 * math.log(2), rel=1e-6)


def test_soft_mask_remedies_label_smoothing_blur_and_noise():
    z = torch.full((4,), math.log(9.0))  # sigmoid = 0.9
    entropy_09 = -(0.9 * math.log(0.9) + 0.1 * math.log(0.1))
    very_fake = torch.full((4,), -30.0)
    assert float(discriminator_loss(z, very_fake, real_label=0.9)) == pytest.approx(entropy_09, abs=1e-6)
    assert float(discriminator_loss(z, very_fake, real_label=1.0)) == pytest.approx(-math.log(0.9), abs=1e-6)
    from advseg.training.module import AdvSegModule

    y = torch.zeros(1, 1, 32, 32)
    y[0, 0, 15:18, 4:28] = 1
    base = dict(generator={"arch": "unet", "encoder": "resnet18", "encoder_weights": None},
                loss={"terms": {"dice": {"weight": 1.0}}}, phases={"supervised_epochs": 1, "adversarial_epochs": 1},
                optim={})
    m = AdvSegModule(discriminator={"head": "global", "real_blur_px": 1.0, "real_noise": 0.0, "real_label": 0.9}, **base)
    soft = m.real_masks(y)
    assert m.real_label == 0.9 and 0.5 < float(soft.max()) < 1.0
    assert float(soft.sum()) == pytest.approx(float(y.sum()), rel=0.02)  # blur moves mass, keeps it
    m = AdvSegModule(discriminator={"head": "global", "real_noise": 0.1}, **base)
    torch.manual_seed(0)
    noisy = m.real_masks(y)
    assert 0.0 <= float(noisy.min()) and float(noisy.max()) <= 1.0 and 0.03 < float((noisy - y).abs().mean()) < 0.1
    assert torch.equal(AdvSegModule(discriminator={"head": "global"}, **base).real_masks(y), y)


def test_one_iou_for_validation_evaluation_and_export_agreement():
    from advseg.metrics.pixel import confusion, iou, mask_iou, per_image

    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b = rng.random((2, 17, 23)) > rng.uniform(0.2, 0.9, size=(2, 1, 1))
        expected = np.logical_and(a, b).sum() / np.logical_or(a, b).sum()
        assert mask_iou(a, b) == pytest.approx(expected)
        assert mask_iou(torch.from_numpy(a), torch.from_numpy(b)) == pytest.approx(expected)
        assert float(per_image(torch.from_numpy(a)[None], torch.from_numpy(b)[None])["iou"][0]) == pytest.approx(expected)
    empty = np.zeros((8, 8), bool)
    assert mask_iou(empty, empty) == 1.0  # two predictions that agree on an empty frame
    assert float(iou(*confusion(torch.zeros(1, 8, 8), torch.zeros(1, 8, 8)))[0]) == 0.0  # no needle: no overlap score
    one = empty.copy()
    one[2:4, 2:6] = True
    assert mask_iou(one, empty) == 0.0 and mask_iou(one, one) == 1.0


@pytest.mark.parametrize("arch", ["unet", "attention_unet", "unetplusplus"])
def test_a_shallow_encoder_keeps_no_stage_it_never_runs(arch, tmp_path):
    """resnet18 at encoder_depth=4 (the quickstart): smp kept the fifth stage (8.4 M of 11.2 M weights) that its
    forward skips; the generator drops it, computes what smp's full model computes, and still loads a checkpoint
    written with those weights (before the pruning)."""
    import segmentation_models_pytorch as smp

    from advseg.inference import Segmenter

    torch.manual_seed(0)
    spec = dict(arch=arch, encoder="resnet18", encoder_depth=4, decoder_channels=[32, 16, 8, 8])
    g = build_generator(**spec)
    assert g.training  # the probe forward leaves the mode as it was
    g.eval()
    keys = list(g.state_dict())
    assert g.advseg_pruned == ("encoder.layer4.",) and not any(k.startswith("encoder.layer4.") for k in keys)
    assert any(k.startswith("encoder.layer3.") for k in keys)
    torch.manual_seed(0)
    full = (AttentionUnet if arch == "attention_unet" else lambda **kw: smp.create_model(arch=arch, **kw))(
        encoder_name="resnet18", encoder_weights=None, in_channels=1, classes=1, encoder_depth=4,
        decoder_channels=[32, 16, 8, 8]).eval()
    ref = full.state_dict()
    assert all(torch.equal(v, ref[k]) for k, v in g.state_dict().items())  # same init, BN statistics untouched
    n_full, n_own = (sum(p.numel() for p in m.parameters()) for m in (full, g))
    assert n_full - n_own == sum(p.numel() for p in full.encoder.layer4.parameters()) > 8_000_000
    missing = torch.nn.Module.load_state_dict(full, g.state_dict(), strict=False).missing_keys
    assert missing and all(k.startswith("encoder.layer4.") for k in missing)
    x = torch.rand(2, 1, 64, 64)
    with torch.no_grad():
        assert torch.equal(g(x), full(x))
    # a checkpoint holding the fifth stage (written before the pruning) loads, with the same outputs
    ckpt = tmp_path / "old.ckpt"
    torch.save({"hyper_parameters": {"generator": spec, "preprocess": {"image_size": [64, 64], "multiple": 32}},
                "state_dict": {f"generator.{k}": v for k, v in full.state_dict().items()}}, ckpt)
    frame = (np.random.default_rng(0).random((64, 64)) * 255).astype(np.uint8)
    seg = Segmenter.from_checkpoint(ckpt)
    with torch.no_grad():
        ref = torch.sigmoid(full(torch.from_numpy(seg.prepare(frame)[0]))).numpy()[0, 0]
    assert np.allclose(seg.predict(frame).prob, ref, atol=1e-6)
    assert build_generator(arch="unet", encoder="resnet18").advseg_pruned == ()  # five stages: every one runs


def test_a_resumed_checkpoint_with_the_unused_stage_loads_into_the_pruned_module():
    """Lightning's resume: on_load_checkpoint drops the fifth stage a checkpoint written before the pruning holds,
    so the strict state-dict load that follows fits the module."""
    import segmentation_models_pytorch as smp
    from conftest import compose_cfg

    from advseg.training.run import build_module

    module = build_module(compose_cfg("train", ["experiment=quickstart"]), (128, 128))
    full = smp.create_model(arch="unet", encoder_name="resnet18", encoder_weights=None, in_channels=1, classes=1,
                            encoder_depth=4, decoder_channels=[32, 16, 8, 8])
    state = {f"generator.{k}": v for k, v in full.state_dict().items()}
    state.update({k: v for k, v in module.state_dict().items() if not k.startswith("generator.")})
    checkpoint = {"state_dict": dict(state)}
    module.on_load_checkpoint(checkpoint)
    assert not any(k.startswith("generator.encoder.layer4.") for k in checkpoint["state_dict"])
    module.load_state_dict(checkpoint["state_dict"], strict=True)
    assert torch.equal(module.generator.encoder.conv1.weight, full.encoder.conv1.weight)


@pytest.mark.parametrize("encoder", ["mobilenet_v2", "efficientnet-b0"])
def test_an_encoder_that_runs_slices_of_its_stages_keeps_them(encoder):
    """mobilenet_v2's encoder runs slices of ``features``, never ``features`` itself: nothing it runs is dropped."""
    import segmentation_models_pytorch as smp

    torch.manual_seed(0)
    g = build_generator("unet", encoder, encoder_depth=4, decoder_channels=[32, 16, 8, 8]).eval()
    torch.manual_seed(0)
    full = smp.create_model(arch="unet", encoder_name=encoder, encoder_weights=None, in_channels=1, classes=1,
                            encoder_depth=4, decoder_channels=[32, 16, 8, 8]).eval()
    own, ref = g.state_dict(), full.state_dict()
    assert all(torch.equal(v, ref[k]) for k, v in own.items())  # same initial weights and untouched BN statistics
    missing = torch.nn.Module.load_state_dict(full, own, strict=False).missing_keys
    assert all(k.startswith("encoder.") for k in missing)
    x = torch.rand(1, 1, 64, 64)
    with torch.no_grad():
        assert torch.equal(g(x), full(x))
