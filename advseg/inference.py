"""Frame-by-frame inference: a trained generator with its run's pre-processing, at native resolution.

An export (ONNX Runtime, OpenVINO) runs without importing PyTorch: torch, smp and the generator code
load only for a checkpoint or a TorchScript export (about 2 s of a deployed command's start-up).
"""

from __future__ import annotations

import json
import numbers
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Iterator, TypeVar

import numpy as np

from .adaptation import ADAPT_MODES
from .checkpoint import CheckpointError, load_state_into, load_training_checkpoint
from .data.crop import CROP_MODES, CropBox, find_imaging_region
from .data.letterbox import Letterbox, LetterboxParams
from .data.normalise import normalise_resized

if TYPE_CHECKING:
    import torch.nn as nn

T = TypeVar("T")


@dataclass
class Prediction:
    prob: np.ndarray  # float32, native grid
    mask: np.ndarray  # bool, native grid
    pre_ms: float
    net_ms: float
    post_ms: float
    crop: CropBox  # the part of the frame the network saw (the whole frame without crop=auto)


EXPORT_SUFFIXES = (".json", ".onnx", ".xml", ".pt")


def export_sidecar(path: str | Path) -> Path | None:
    """The ``model.json`` of an export given as its folder, that file or its model file; None for a checkpoint."""
    path = Path(str(path))
    if path.is_dir() and (path / "model.json").is_file():
        return path / "model.json"
    if path.suffix not in EXPORT_SUFFIXES:
        return None
    return path if path.suffix == ".json" else path.parent / "model.json"


class ExportedNetwork:
    """An exported generator (ONNX Runtime, OpenVINO or TorchScript) behind one ``__call__``."""

    def __init__(self, path: Path, fmt: str, threads: int | None = None, trust_torchscript: bool = False,
                 low_precision: bool = False):
        """``low_precision`` (an ``fp16=true`` OpenVINO export): let OpenVINO compute in fp16/bf16 where the CPU
        can; otherwise it computes in fp32 (its CPU default is bf16 on CPUs with AVX-512 BF16 or AMX, which
        moves probabilities by up to 0.05). Calls are thread-safe for every format: an OpenVINO call takes an infer
        request of its own from a pool (:meth:`start`)."""
        self.path, self.format = path, fmt
        self._idle: deque = deque()  # OpenVINO infer requests free for :meth:`start`
        self._idle_lock = threading.Lock()
        if fmt == "torchscript" and not trust_torchscript:
            # torch.jit.load runs the file's scripted code (a crafted __setstate__ can write any file).
            raise CheckpointError(f"model={path}: a TorchScript export runs code when it is loaded; pass "
                                  "trust_torchscript=true only for a file you made or trust, or export to onnx or "
                                  "openvino (data, not code)")
        try:
            if fmt == "onnx":
                import onnxruntime as ort

                opts = ort.SessionOptions()
                if threads:
                    opts.intra_op_num_threads = threads
                self._sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
                self.input_shape = tuple(self._sess.get_inputs()[0].shape[-2:])
            elif fmt == "openvino":
                import openvino as ov

                core = ov.Core()
                if threads:
                    core.set_property("CPU", {"INFERENCE_NUM_THREADS": int(threads)})
                model = core.read_model(str(path))
                self.input_shape = tuple(int(d) for d in model.inputs[0].get_partial_shape()[-2:].to_shape())
                self._compiled = core.compile_model(
                    model, "CPU", {"INFERENCE_PRECISION_HINT": "f16" if low_precision else "f32"})
            elif fmt == "torchscript":
                import torch

                self._module = torch.jit.load(str(path), map_location="cpu").eval()
                self.input_shape = None
            else:
                raise ValueError(f"unknown export format {fmt!r}")
        except ImportError as e:
            raise CheckpointError(f"model={path}: format {fmt} needs the export extra (pip install -e '.[export]'): "
                                  f"{e}") from None
        except Exception as e:  # each runtime raises its own kinds on a truncated or foreign file
            first = (str(e).strip().splitlines() or [type(e).__name__])[0]
            raise CheckpointError(f"model={path}: not a readable {fmt} model ({first[:160]})") from None

    @property
    def asynchronous(self) -> bool:
        """Whether :meth:`start` returns before the inference ends (OpenVINO: its own threads run it)."""
        return self.format == "openvino"

    def start(self, x: np.ndarray) -> Callable[[], np.ndarray]:
        """Begin inference on ``x``; the returned function waits for and returns its output (once).

        OpenVINO runs it on an infer request of a pool (``start_async``), so the caller's thread prepares the
        next frame meanwhile; the other formats compute here and the function returns the result."""
        if not self.asynchronous:
            out = self(x)
            return lambda: out
        with self._idle_lock:
            request = self._idle.popleft() if self._idle else self._compiled.create_infer_request()
        request.start_async({0: x})

        def result() -> np.ndarray:
            try:
                request.wait()
                return np.array(request.get_output_tensor(0).data)  # a copy: the request is used again
            finally:
                with self._idle_lock:
                    self._idle.append(request)
        return result

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.format == "onnx":
            return self._sess.run(None, {"image": x})[0]
        if self.format == "openvino":  # a request runs one inference at a time: each call takes one of the pool
            return self.start(x)()
        import torch

        with torch.inference_mode():
            return self._module(torch.from_numpy(x)).numpy()


TTA_MODES = ("none", "flip")


@dataclass
class _Pending:
    """A frame between :meth:`Segmenter._begin` and :meth:`Segmenter._finish`: its network outputs still to come."""

    box: CropBox
    letterbox: LetterboxParams
    outputs: list[Callable[[], np.ndarray]]
    t0: float
    t1: float


@dataclass(frozen=True)
class SegmenterOptions:
    """The one rule for the network a verb runs (eval, predict, monitor, reposition, gradcam).

    Exactly one of ``model`` (an export) and ``ckpt_path`` (a training checkpoint, never an export);
    the other fields are the same keys in every verb's config. ``adapt``/``adapt_frames`` are applied
    by the verb, which knows the frames to adapt on. Values are checked here, naming the key.
    """

    ckpt_path: str | None = None
    model: str | None = None
    device: str = "cpu"
    threshold: float | None = None
    crop: str | None = None
    tta: str = "none"
    trust_torchscript: bool = False
    adapt: str = "none"
    adapt_frames: int = 64

    def __post_init__(self) -> None:
        if bool(self.model) == bool(self.ckpt_path):
            raise ValueError("give exactly one of ckpt_path=RUN/checkpoints/best.ckpt and model=EXPORT/model.json"
                             + (f" (got both: ckpt_path={self.ckpt_path}, model={self.model})" if self.model else ""))
        if self.tta not in TTA_MODES:
            raise ValueError(f"tta={self.tta!r}: must be one of {list(TTA_MODES)}")
        if self.adapt not in ADAPT_MODES:
            raise ValueError(f"adapt={self.adapt!r}: must be one of {list(ADAPT_MODES)}")
        n = self.adapt_frames
        if isinstance(n, bool) or not isinstance(n, int) or n < 2:
            raise ValueError(f"adapt_frames={n!r}: must be an integer >= 2")

    @classmethod
    def from_config(cls, cfg: Any, **given: Any) -> "SegmenterOptions":
        """The fields from a verb's config (a DictConfig or mapping; absent or null keys keep their defaults),
        ``given`` overriding them."""
        values = {f.name: cfg.get(f.name) for f in fields(cls) if cfg.get(f.name) is not None}
        values.update({k: v for k, v in given.items() if v is not None})
        for key in ("ckpt_path", "model", "device", "tta", "adapt", "crop"):
            if key in values:
                values[key] = str(values[key])
        if "trust_torchscript" in values:
            values["trust_torchscript"] = bool(values["trust_torchscript"])
        return cls(**values)

    def without_adaptation(self) -> "SegmenterOptions":
        """These options, refused when they ask for ``adapt`` (for verbs with no frames to adapt on first)."""
        if self.adapt != "none":
            raise ValueError(f"adapt={self.adapt}: adaptation is applied by eval.py and predict.py only")
        return self

    def build(self, threads: int | None = None) -> "Segmenter":
        """The segmenter these options name."""
        kw = dict(device=self.device, threshold=self.threshold, crop=self.crop, tta=self.tta)
        if self.ckpt_path:
            return Segmenter.from_checkpoint(self.ckpt_path, **kw)
        return Segmenter.from_model(self.model, threads=threads, trust_torchscript=self.trust_torchscript, **kw)


class Segmenter:
    """[Crop to the imaging field] -> normalise -> letterbox -> network -> sigmoid -> back to the
    native grid -> threshold. With ``crop="auto"`` the result is placed back into the full frame.

    ``tta="flip"`` (test-time mirroring, as nnU-Net does by default) averages the probabilities of
    the frame and of its left-right mirror image, mirrored back: a B-mode frame mirrored about its
    centre line is what the probe turned by 180 degrees sees, so the network should agree with itself.
    It costs a second forward pass (batched with the first for a PyTorch generator).

    The network is a PyTorch generator (a checkpoint) or an :class:`ExportedNetwork`
    (:meth:`from_model` on ``scripts/export.py`` output); pre- and post-processing are the same.
    """

    def __init__(self, generator: nn.Module | None, letterbox: Letterbox, normalisation: str = "minmax",
                 threshold: float = 0.5, device: str = "cpu", crop: str = "none",
                 network: ExportedNetwork | None = None, phase: str | None = None, tta: str = "none"):
        if crop not in CROP_MODES:
            raise ValueError(f"crop={crop!r}: must be one of {list(CROP_MODES)}")
        if tta not in TTA_MODES:
            raise ValueError(f"tta={tta!r}: must be one of {list(TTA_MODES)}")
        if (generator is None) == (network is None):
            raise ValueError("Segmenter needs exactly one of a generator and an exported network")
        if isinstance(threshold, bool) or not isinstance(threshold, numbers.Real) or not 0.0 <= float(threshold) <= 1.0:
            raise ValueError(f"threshold={threshold!r}: must be a probability, 0 to 1")
        self.generator = None
        if generator is not None:
            import torch

            # NHWC: oneDNN's faster convolution kernels on CPU (about 15 % per frame at 128 x 128).
            self.generator = generator.to(device, memory_format=torch.channels_last).eval()
        self.network = network
        self.letterbox, self.normalisation, self.threshold = letterbox, normalisation, float(threshold)
        self.crop, self.tta = crop, tta
        self.device = str(device)
        self.phase = phase  # the training phase that wrote the weights (supervised | adversarial), when recorded
        self.adapted_frames = 0  # frames the batch-norm statistics were re-estimated on (adapt=bn)

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str = "cpu", threshold: float | None = None,
                        crop: str | None = None, tta: str = "none") -> Segmenter:
        """Rebuild the generator and its pre-processing from an AdvSeg training checkpoint (``crop``: the run's by default)."""
        from .models.generators import build_generator, without_pruned

        ckpt = load_training_checkpoint(path)
        hp = ckpt["hyper_parameters"]
        gen_cfg = dict(hp["generator"], encoder_weights=None, init=None)  # the checkpoint holds the weights
        generator = build_generator(**gen_cfg)
        state = {k[len("generator."):]: v for k, v in ckpt["state_dict"].items() if k.startswith("generator.")}
        load_state_into(generator, without_pruned(generator, state), "ckpt_path", path)
        pre = hp.get("preprocess") or {}
        size = pre.get("image_size")
        lb = Letterbox(tuple(size) if size else None, int(pre.get("multiple", 32)))
        thr = threshold if threshold is not None else (hp.get("val") or {}).get("threshold", 0.5)
        return cls(generator, lb, pre.get("normalisation", "minmax"), thr, device, crop or pre.get("crop") or "none",
                   phase=ckpt.get("advseg_phase"), tta=tta)

    @classmethod
    def from_config(cls, cfg: Any, threads: int | None = None) -> "Segmenter":
        """The network a verb's config names (:class:`SegmenterOptions`)."""
        return SegmenterOptions.from_config(cfg).build(threads)

    @classmethod
    def from_model(cls, path: str | Path, device: str = "cpu", threshold: float | None = None,
                   crop: str | None = None, threads: int | None = None, tta: str = "none",
                   trust_torchscript: bool = False, require_check: bool = True) -> "Segmenter":
        """A checkpoint (``.ckpt``) or an export: its folder, its ``model.json`` or the model file next to it.

        The export's ``"file"`` must lie inside the folder of its ``model.json`` (no absolute path, no
        ``..``, no link out of it); a TorchScript export loads only with ``trust_torchscript``."""
        sidecar = export_sidecar(path)
        if sidecar is None:  # a checkpoint, or something the checkpoint loader names
            return cls.from_checkpoint(path, device, threshold, crop, tta)
        if not sidecar.is_file():
            raise CheckpointError(f"model={path}: no model.json beside it (export with scripts/export.py)")
        try:
            spec = json.loads(sidecar.read_text())
            fmt, name = spec["format"], spec["file"]
            size, multiple = spec["image_size"], int(spec["multiple"])
            if not isinstance(name, str) or not isinstance(fmt, str):
                raise TypeError("format and file must be strings")
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
            raise CheckpointError(f"model={sidecar}: not an AdvSeg export description ({type(e).__name__}: {e})") from None
        if not (isinstance(size, list) and len(size) == 2 and all(isinstance(v, int) and not isinstance(v, bool)
                                                                   and v > 0 for v in size)) or multiple < 1:
            raise CheckpointError(f"model={sidecar}: image_size={size!r} and multiple={multiple} must be [rows, cols] "
                                  "positive integers and a positive integer")
        file = sidecar.parent / name
        folder = sidecar.parent.resolve()
        if Path(name).is_absolute() or ".." in Path(name).parts or not file.resolve().is_relative_to(folder):
            raise CheckpointError(f"model={sidecar}: its file {name!r} must be inside {sidecar.parent}")
        if not file.is_file():
            raise CheckpointError(f"model={sidecar}: its model file {file} is missing")
        if require_check and not isinstance(spec.get("check"), dict):
            raise CheckpointError(f"model={sidecar}: has no check against its checkpoint (an interrupted or foreign "
                                  "export); export again with scripts/export.py")
        net = ExportedNetwork(file, fmt, threads, trust_torchscript, low_precision=bool(spec.get("fp16")))
        want = tuple(int(v) for v in spec.get("input_shape", []))
        if net.input_shape is not None and all(isinstance(v, int) for v in net.input_shape) and net.input_shape != want:
            raise CheckpointError(f"model={file}: input {list(net.input_shape)} does not match {sidecar.name}'s "
                                  f"input_shape {list(want)}")
        padded = tuple(-(-v // multiple) * multiple for v in size)
        if want and padded != want:
            raise CheckpointError(f"model={sidecar}: image_size {size} padded to a multiple of {multiple} is "
                                  f"{list(padded)}, not the network's input_shape {list(want)}")
        thr = threshold if threshold is not None else float(spec.get("threshold", 0.5))
        return cls(None, Letterbox(tuple(size), multiple), spec.get("normalisation", "minmax"), thr, device,
                   crop or spec.get("crop") or "none", network=net, phase=spec.get("checkpoint_phase"), tta=tta)

    def adapt_batchnorm(self, frames: Iterable[np.ndarray]) -> int:
        """``adapt=bn``: the generator's batch-norm statistics re-estimated on these native frames
        (prepared as :meth:`predict` prepares them; one batch per input shape). Returns the count."""
        if self.generator is None:
            raise ValueError("adapt=bn needs a training checkpoint (ckpt_path=...): an export's normalisation is "
                             "fixed in its graph")
        import torch

        from .adaptation import reestimate_batchnorm

        groups: dict[tuple[int, ...], list[np.ndarray]] = {}
        for image in frames:
            x, _ = self.prepare(self.field(image).crop(image))
            groups.setdefault(x.shape, []).append(x)
        batches = (torch.from_numpy(np.concatenate(g)).to(self.device).contiguous(memory_format=torch.channels_last)
                   for g in groups.values())
        self.adapted_frames = reestimate_batchnorm(self.generator, batches)
        return self.adapted_frames

    def field(self, image: np.ndarray) -> CropBox:
        """The part of a native frame the network sees: the imaging field (``crop="auto"``) or all of it."""
        return find_imaging_region(image) if self.crop == "auto" else CropBox.whole(image.shape)

    def prepare(self, image: np.ndarray) -> tuple[np.ndarray, LetterboxParams]:
        """The network input for one native frame (normalise, resize, pad: 1 x 1 x H x W float32) and the letterbox used."""
        p = self.letterbox.params(image.shape[:2])
        x = normalise_resized(image, self.normalisation, lambda a: self.letterbox.resize(a, p))
        x = self.letterbox.pad(x, p)
        return np.ascontiguousarray(x, dtype=np.float32)[None, None], p

    def _generator_probs(self, x: np.ndarray) -> list[np.ndarray]:
        import torch

        with torch.inference_mode():
            xt = torch.from_numpy(x).to(self.device)
            batch = torch.cat([xt, xt.flip(-1)]) if self.tta == "flip" else xt
            logits = self.generator(batch.contiguous(memory_format=torch.channels_last))
            return list(torch.sigmoid(logits)[:, 0].float().cpu().numpy())  # .cpu() waits for a GPU

    def predict(self, image: np.ndarray) -> Prediction:
        """Segment one native grayscale frame (uint8 or uint16)."""
        return self._finish(self._begin(image))

    def _begin(self, image: np.ndarray) -> _Pending:
        """Prepare a frame and start its network (an asynchronous export returns while it runs)."""
        t0 = time.perf_counter()
        box = self.field(image)
        x, p = self.prepare(box.crop(image))
        t1 = time.perf_counter()
        if self.network is not None:  # an export takes one frame at a time (its batch size is fixed)
            views = [x, x[..., ::-1].copy()] if self.tta == "flip" else [x]
            return _Pending(box, p, [self.network.start(v) for v in views], t0, t1)
        probs = self._generator_probs(x)
        return _Pending(box, p, [lambda pr=pr: pr for pr in probs], t0, t1)

    def _finish(self, pending: _Pending) -> Prediction:
        """Wait for a frame's network and map its probabilities back to the native grid."""
        box, p, t0, t1 = pending.box, pending.letterbox, pending.t0, pending.t1
        if self.network is not None:
            probs = [1.0 / (1.0 + np.exp(-out()[0, 0].astype(np.float32))) for out in pending.outputs]
        else:
            probs = [out() for out in pending.outputs]
        prob = probs[0] if len(probs) == 1 else 0.5 * (probs[0] + probs[1][:, ::-1])
        t2 = time.perf_counter()
        # cv2.resize returns a fresh array and the network's output is this call's own: no copy is needed
        prob = self.letterbox.to_native(prob, p, nearest=False).astype(np.float32, copy=False)
        prob = prob if box.is_whole else box.uncrop(prob)
        mask = prob > self.threshold
        t3 = time.perf_counter()
        return Prediction(prob, mask, 1000 * (t1 - t0), 1000 * (t2 - t1), 1000 * (t3 - t2), box)

    def predict_stream(self, items: Iterable[T], image: Callable[[T], np.ndarray],
                       workers: int = 1) -> Iterator[tuple[T, Prediction]]:
        """``(item, predict(image(item)))`` for each item, in order, with up to ``workers`` frames segmented at once
        (on a small CPU one frame's pre- and post-processing overlap another's network): an OpenVINO export runs
        them as asynchronous requests from this thread, the checkpoint and ONNX Runtime in threads (the network,
        OpenCV and NumPy release the GIL). Each prediction equals :meth:`predict`'s; at most ``workers + 1`` are
        held; ``net_ms`` is then the time from a frame's start to its result."""
        if workers <= 1:
            for item in items:
                yield item, self.predict(image(item))
            return
        if self.network is not None and self.network.asynchronous:
            yield from self._stream_async(items, image, workers)
            return
        pool = ThreadPoolExecutor(workers, thread_name_prefix="advseg-predict")
        pending: deque = deque()
        try:
            for item in items:
                pending.append((item, pool.submit(self.predict, image(item))))
                if len(pending) > workers:
                    done, future = pending.popleft()
                    yield done, future.result()
            while pending:
                done, future = pending.popleft()
                yield done, future.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    def _stream_async(self, items: Iterable[T], image: Callable[[T], np.ndarray],
                      workers: int) -> Iterator[tuple[T, Prediction]]:
        """:meth:`predict_stream` for an asynchronous export: one thread, ``workers`` frames in flight on the
        runtime's own threads (OpenVINO called from several Python threads at once deadlocked once in testing;
        its asynchronous requests are the documented way)."""
        started: deque = deque()
        source = iter(items)
        while True:
            try:
                item = next(source)
                begun = self._begin(image(item))
            except StopIteration:
                break
            except Exception:  # the frames already started come out before a later frame's error is raised
                while started:
                    done, pending = started.popleft()
                    yield done, self._finish(pending)
                raise
            started.append((item, begun))
            if len(started) >= workers:
                done, pending = started.popleft()
                yield done, self._finish(pending)
        while started:
            done, pending = started.popleft()
            yield done, self._finish(pending)
