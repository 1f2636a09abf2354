"""Generator registry: any segmentation-models-pytorch architecture, plus an attention-gated U-Net.

One factory, :func:`build_generator`, 1-channel input, 1-channel logits out. smp 0.6 has no
Oktay-style attention U-Net (its ``scse`` is channel/spatial squeeze-excitation), so
``attention_unet`` adds additive attention gates (Oktay et al. 2018) on the skip connections of
smp's U-Net decoder, which keeps every smp encoder available.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import segmentation_models_pytorch as smp
import torch
import torch.nn as nn
import torch.nn.functional as F

from .names import canonical_arch


class AttentionGate(nn.Module):
    """Additive attention gate: ``skip * sigmoid(psi(relu(W_g g + W_x skip)))``."""

    def __init__(self, gate_channels: int, skip_channels: int, inter_channels: int | None = None):
        super().__init__()
        inter = inter_channels or max(skip_channels // 2, 1)
        self.w_g = nn.Sequential(nn.Conv2d(gate_channels, inter, 1, bias=False), nn.BatchNorm2d(inter))
        self.w_x = nn.Sequential(nn.Conv2d(skip_channels, inter, 1, bias=False), nn.BatchNorm2d(inter))
        self.psi = nn.Sequential(nn.Conv2d(inter, 1, 1), nn.BatchNorm2d(1), nn.Sigmoid())

    def forward(self, gate: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        alpha = self.psi(F.relu(self.w_g(gate) + self.w_x(skip)))
        self.last_alpha = alpha.detach()
        return skip * alpha


class _GatedDecoderBlock(nn.Module):
    """Wraps an smp ``UnetDecoderBlock``: the upsampled decoder feature gates the skip."""

    def __init__(self, block: nn.Module, gate: AttentionGate | None):
        super().__init__()
        self.block, self.gate = block, gate

    def forward(self, feature_map, target_height, target_width, skip_connection=None):
        b = self.block
        x = F.interpolate(feature_map, size=(target_height, target_width), mode=b.interpolation_mode)
        if skip_connection is not None:
            skip = self.gate(x, skip_connection) if self.gate is not None else skip_connection
            x = b.attention1(torch.cat([x, skip], dim=1))
        x = b.conv2(b.conv1(x))
        return b.attention2(x)


class AttentionUnet(smp.Unet):
    """smp U-Net whose decoder skip connections pass through attention gates."""

    def __init__(self, **kwargs: Any):
        super().__init__(**kwargs)
        enc = list(self.encoder.out_channels)[1:][::-1]
        dec = list(kwargs.get("decoder_channels", (256, 128, 64, 32, 16)))
        in_ch = [enc[0]] + dec[:-1]
        skip_ch = enc[1:] + [0]
        blocks = []
        for block, g, s in zip(self.decoder.blocks, in_ch, skip_ch):
            blocks.append(_GatedDecoderBlock(block, AttentionGate(g, s) if s > 0 else None))
        self.decoder.blocks = nn.ModuleList(blocks)


def available_architectures() -> list[str]:
    """``attention_unet`` plus every architecture smp can create."""
    from segmentation_models_pytorch import MODEL_ARCHITECTURES_MAPPING

    return ["attention_unet"] + sorted(MODEL_ARCHITECTURES_MAPPING)


def build_generator(
    arch: str = "unet",
    encoder: str = "resnet34",
    encoder_weights: str | None = None,
    encoder_depth: int = 5,
    decoder_channels: Sequence[int] | None = None,
    in_channels: int = 1,
    classes: int = 1,
    init: str | None = None,
    **kwargs: Any,
) -> nn.Module:
    """Create a generator; ``encoder_weights`` is None, ``imagenet`` (cached) or a local file path;
    ``init`` is a checkpoint (``scripts/pretrain.py`` output or a training run) whose generator
    weights it starts from."""
    name = canonical_arch(arch)
    extra = dict(kwargs)
    if decoder_channels is not None:
        extra["decoder_channels"] = list(decoder_channels)
    if encoder_depth != 5:
        extra["encoder_depth"] = encoder_depth
    hub_weights = encoder_weights if encoder_weights in (None, "imagenet") else None
    common = dict(encoder_name=encoder, encoder_weights=hub_weights, in_channels=in_channels, classes=classes, **extra)
    try:
        if name == "attention_unet":
            model = AttentionUnet(**common)
        else:
            model = smp.create_model(arch=name, **common)
    except KeyError as e:
        raise ValueError(f"generator: {e.args[0] if e.args else e} (arch='{arch}', encoder='{encoder}')") from None
    except Exception as e:  # hub download failures when offline
        if hub_weights is not None:
            raise FileNotFoundError(_imagenet_missing(encoder, e)) from None
        raise
    if encoder_weights not in (None, "imagenet"):
        load_encoder_weights(model, encoder_weights)
    model.advseg_pruned = prune_unused_stages(model.encoder, in_channels, encoder_depth, "encoder.")
    if init:
        load_generator_init(model, init)
    model.advseg_arch = name
    return model


def prune_unused_stages(encoder: nn.Module, in_channels: int, depth: int, prefix: str = "") -> tuple[str, ...]:
    """Delete the encoder's stages that a ``depth``-stage forward never runs; returns their state-dict prefixes.

    smp keeps every stage of a shallower encoder: resnet18 at depth 4 carried its fifth stage's 8.4 M unused
    weights (of 11.2 M) in every checkpoint and model summary."""
    if depth >= 5:
        return ()
    # A stage counts as run when it or any module inside it ran: mobilenet_v2's encoder calls slices of its
    # ``features``, never ``features`` itself.
    ran: set[str] = set()
    hooks = [m.register_forward_hook(lambda *_, n=n: ran.add(n)) for n, m in encoder.named_modules() if n]
    training = encoder.training
    encoder.eval()  # in train mode the probe would move the batch-norm running statistics
    try:
        with torch.no_grad():
            encoder(torch.zeros(1, in_channels, 64, 64))
    finally:
        encoder.train(training)
        for h in hooks:
            h.remove()
    used = {n.split(".")[0] for n in ran}
    unused = [n for n, child in encoder.named_children() if n not in used and any(True for _ in child.parameters())]
    for n in unused:
        delattr(encoder, n)
    return tuple(f"{prefix}{n}." for n in unused)


def without_pruned(model: nn.Module, state: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``state`` less the weights of stages :func:`prune_unused_stages` removed from ``model`` (checkpoints
    written before the pruning hold them); ``prefix``: the generator's own prefix in ``state``."""
    dead = tuple(prefix + p for p in getattr(model, "advseg_pruned", ()))
    return {k: v for k, v in state.items() if not k.startswith(dead)} if dead else state


def imagenet_source(encoder: str) -> dict[str, str] | None:
    """Where smp reads an encoder's ImageNet weights: the Hugging Face repo, revision and cache folder."""
    from huggingface_hub import constants
    from segmentation_models_pytorch.encoders import encoders

    settings = encoders.get(encoder, {}).get("pretrained_settings", {}).get("imagenet")
    if not settings or "repo_id" not in settings:
        return None
    repo, rev = settings["repo_id"], settings["revision"]
    folder = Path(constants.HF_HUB_CACHE) / ("models--" + repo.replace("/", "--")) / "snapshots" / rev
    return {"repo_id": repo, "revision": rev, "folder": str(folder)}


def _imagenet_missing(encoder: str, error: Exception) -> str:
    src = imagenet_source(encoder)
    why = " ".join(f"{type(error).__name__}: {error}".split())[:160]
    if src is None:
        return f"generator.encoder_weights=imagenet: encoder '{encoder}' has no ImageNet weights in smp ({why})"
    return (f"generator.encoder_weights=imagenet: the ImageNet weights of encoder '{encoder}' could not be read "
            f"({why}). Offline, fill {src['folder']} with config.json and model.safetensors of {src['repo_id']} "
            f"(e.g. `huggingface-cli download {src['repo_id']} --revision {src['revision']}` where there is network, "
            f"then copy the cache), or pass generator.encoder_weights=/path/to/encoder.pth or null")


def load_generator_init(model: nn.Module, path: str | Path) -> None:
    """Generator weights from a checkpoint's ``state_dict["generator.*"]``; every key must match."""
    from ..checkpoint import CheckpointError, load_checkpoint, load_state_into

    state = load_checkpoint(path, "generator.init").get("state_dict")
    if not isinstance(state, dict):
        raise CheckpointError(f"generator.init={path}: no state_dict (expected scripts/pretrain.py output or a run "
                              f"checkpoint)")
    gen = {k[len("generator."):]: v for k, v in state.items() if k.startswith("generator.")}
    if not gen:
        raise CheckpointError(f"generator.init={path}: holds no generator weights")
    load_state_into(model, without_pruned(model, gen), "generator.init", path)


def load_encoder_weights(model: nn.Module, path: str | Path) -> None:
    """Load an encoder state dict from a ``.pth``/``.pt``/``.safetensors`` file.

    Keys may carry an ``encoder.`` prefix (a full-model file); RGB first-layer kernels are summed
    over their input channels for a 1-channel model, as smp does for pretrained weights.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"generator.encoder_weights: file '{path}' not found")
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        state = load_file(str(path))
    else:
        from ..checkpoint import load_checkpoint  # refuses pickles that would run code, names the key

        state = load_checkpoint(path, "generator.encoder_weights")
        state = state.get("state_dict", state)
    if any(k.startswith("encoder.") for k in state):
        state = {k[len("encoder."):]: v for k, v in state.items() if k.startswith("encoder.")}
    own = model.encoder.state_dict()
    for k, v in list(state.items()):
        if k in own and v.ndim == 4 and own[k].shape[1] != v.shape[1] and own[k].shape[0] == v.shape[0]:
            state[k] = v.sum(dim=1, keepdim=True).repeat(1, own[k].shape[1], 1, 1) / own[k].shape[1]
    missing, _ = nn.Module.load_state_dict(model.encoder, state, strict=False)  # smp overrides it (no result)
    if missing:
        raise ValueError(f"generator.encoder_weights: '{path}' lacks {len(missing)} encoder keys, e.g. {missing[:3]}")


def input_multiple(model: nn.Module) -> int:
    """The multiple that input sides must have for this model (1 when any size works)."""
    if getattr(model, "requires_divisible_input_shape", False):
        return int(model.encoder.output_stride)
    return 1


def check_input_size(model: nn.Module, shape: Sequence[int], multiple_key: str = "data.multiple") -> None:
    """Refuse an input size the architecture cannot take, saying which multiple is needed."""
    m = input_multiple(model)
    h, w = int(shape[-2]), int(shape[-1])
    if h % m or w % m:
        arch = getattr(model, "advseg_arch", type(model).__name__)
        raise ValueError(
            f"generator '{arch}' needs input sides that are multiples of {m}, got {h} x {w}: "
            f"set {multiple_key}={max(m, 32) if 32 % m == 0 else m} (the data pipeline pads to it)"
        )
