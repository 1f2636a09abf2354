"""Ultrasound domain-randomisation transforms (albumentations 2.0.8 API), for ``augment=domain``.

Images are float32 in [0, 1], the log-compressed display. Gain and TGC are therefore additive
in this domain and a change of dynamic range is a scaling about white. ``ScreenCapture`` frames
the image as a scanner's screen does (margins, UI text, depth-ruler ticks, a grey-scale bar, the
image off-centre) and moves the mask with it. ``usaugment`` transforms are wrapped by
:func:`seeded_usaugment` so that they draw from the pipeline's own seeded generator.
"""

from __future__ import annotations

import random
import string
from typing import Any

import cv2
import numpy as np
from albumentations.core.transforms_interface import DualTransform, ImageOnlyTransform


def _uniform(rng: random.Random, spec: float | tuple[float, float]) -> float:
    return float(spec) if isinstance(spec, (int, float)) else rng.uniform(*spec)


class TimeGainCompensation(ImageOnlyTransform):
    """A smooth random gain-versus-depth curve (``gain_db`` over ``dynamic_range_db``), as TGC sliders give."""

    def __init__(self, gain_db: float = 6.0, n_knots: int = 5, dynamic_range_db: float = 60.0, p: float = 0.5):
        super().__init__(p=p)
        self.gain_db, self.n_knots, self.dynamic_range_db = gain_db, n_knots, dynamic_range_db

    def get_params(self) -> dict[str, Any]:
        return {"knots": [self.py_random.uniform(-self.gain_db, self.gain_db) for _ in range(self.n_knots)]}

    def apply(self, img: np.ndarray, knots: list[float], **params: Any) -> np.ndarray:
        z = np.linspace(0, 1, img.shape[0])
        curve = np.interp(z, np.linspace(0, 1, len(knots)), knots) / self.dynamic_range_db
        return np.clip(img + curve[:, None].astype(img.dtype), 0, 1)


class DepthGain(ImageOnlyTransform):
    """A smooth random display gain versus depth, multiplying grey levels: ``x' = clip(x * 10^(g(z)/20))``.

    Unlike :class:`TimeGainCompensation` (a shift of the log display) it scales a depth band's needle
    and the tissue around it together, so a needle stays as visible against its neighbours while its
    grey level falls below bright structures at other depths, as a near-field needle over a bright
    deeper layer does on a real screen. ``gain_db`` bounds each knot's amplitude gain."""

    def __init__(self, gain_db: tuple[float, float] = (-9.0, 3.0), n_knots: int = 4, p: float = 0.5):
        super().__init__(p=p)
        self.gain_db, self.n_knots = tuple(gain_db), int(n_knots)

    def get_params(self) -> dict[str, Any]:
        return {"knots": [self.py_random.uniform(*self.gain_db) for _ in range(self.n_knots)]}

    def apply(self, img: np.ndarray, knots: list[float], **params: Any) -> np.ndarray:
        z = np.linspace(0, 1, img.shape[0])
        factor = 10.0 ** (np.interp(z, np.linspace(0, 1, len(knots)), knots) / 20.0)
        return np.clip(img * factor[:, None].astype(img.dtype), 0, 1)


class DynamicRange(ImageOnlyTransform):
    """Re-compress with another dynamic range: ``x' = 1 + (x - 1) * ratio`` (white stays white)."""

    def __init__(self, ratio: tuple[float, float] = (0.7, 1.4), p: float = 0.5):
        super().__init__(p=p)
        self.ratio = ratio

    def get_params(self) -> dict[str, Any]:
        return {"r": _uniform(self.py_random, self.ratio)}

    def apply(self, img: np.ndarray, r: float, **params: Any) -> np.ndarray:
        return np.clip(1.0 + (img - 1.0) * r, 0, 1).astype(img.dtype)


class SpeckleSize(ImageOnlyTransform):
    """Coarser or finer-looking speckle: an anisotropic blur (axial vs lateral) of random size."""

    def __init__(self, sigma_axial: tuple[float, float] = (0.3, 1.2), sigma_lateral: tuple[float, float] = (0.3, 2.0),
                 p: float = 0.5):
        super().__init__(p=p)
        self.sigma_axial, self.sigma_lateral = sigma_axial, sigma_lateral

    def get_params(self) -> dict[str, Any]:
        return {"sa": _uniform(self.py_random, self.sigma_axial), "sl": _uniform(self.py_random, self.sigma_lateral)}

    def apply(self, img: np.ndarray, sa: float, sl: float, **params: Any) -> np.ndarray:
        return cv2.GaussianBlur(img, (0, 0), sigmaX=sl, sigmaY=sa)


class ScreenCapture(DualTransform):
    """Frame the image as a screen capture: shrink it into flat margins, off-centre, with UI marks.

    The mask follows the image's placement; UI text, ruler ticks and the grey-scale bar are drawn
    on the image only (they are never needle).
    """

    def __init__(self, scale: tuple[float, float] = (0.6, 0.95), margin_grey: tuple[float, float] = (0.0, 0.3),
                 p: float = 0.3):
        super().__init__(p=p)
        self.scale, self.margin_grey = scale, margin_grey

    def get_params_dependent_on_data(self, params: dict[str, Any], data: dict[str, Any]) -> dict[str, Any]:
        h, w = params["shape"][:2]
        r = self.py_random
        s = _uniform(r, self.scale)
        sh, sw = max(int(h * s * r.uniform(0.9, 1.1)), 8), max(int(w * s), 8)
        sh, sw = min(sh, h), min(sw, w)
        top, left = r.randint(0, h - sh), r.randint(0, w - sw)
        grey = r.choice([0.0, _uniform(r, self.margin_grey)])
        text = ["".join(r.choice(string.ascii_uppercase + string.digits + " .:") for _ in range(r.randint(4, 14)))
                for _ in range(r.randint(0, 3))]
        text_pos = [(r.randint(0, max(w - 20, 1)), r.randint(8, max(h - 2, 9))) for _ in text]
        ticks = r.random() < 0.7
        bar = r.random() < 0.5
        return {"box": (top, left, sh, sw), "grey": grey, "text": text, "text_pos": text_pos, "ticks": ticks,
                "bar": bar, "seed": r.randint(0, 2**31 - 1)}

    @staticmethod
    def _place(a: np.ndarray, box, fill: float, interp: int) -> np.ndarray:
        top, left, sh, sw = box
        out = np.full_like(a, fill)
        out[top:top + sh, left:left + sw] = cv2.resize(a, (sw, sh), interpolation=interp)
        return out

    def apply(self, img: np.ndarray, box, grey: float, text, text_pos, ticks: bool, bar: bool, seed: int,
              **params: Any) -> np.ndarray:
        out = self._place(img, box, grey, cv2.INTER_AREA)
        h, w = out.shape[:2]
        top, left, sh, sw = box
        bright = float(max(grey + 0.5, 0.8))
        scale = max(h, w) / 900
        if text:  # OpenCV draws text on 8-bit images only
            layer = np.zeros((h, w), np.uint8)
            for t, (x, y) in zip(text, text_pos):
                cv2.putText(layer, t, (x, y), cv2.FONT_HERSHEY_SIMPLEX, max(scale, 0.25), 255, 1, cv2.LINE_AA)
            alpha = layer.astype(out.dtype) / 255
            out = out * (1 - alpha) + bright * alpha
        if ticks:  # depth ruler beside the field
            col = left + sw + 2 if left + sw + 6 < w else max(left - 6, 0)
            for r_ in np.linspace(top, top + sh - 2, np.random.default_rng(seed).integers(4, 12)).astype(int):
                out[r_:r_ + 2, col:col + 4] = bright
        if bar and left > 8:  # grey-scale bar in the left margin
            bh = max(sh // 3, 4)
            out[top:top + bh, 2:min(8, left - 2)] = np.linspace(1, 0, bh, dtype=out.dtype)[:, None]
        return out

    def apply_to_mask(self, mask: np.ndarray, box, **params: Any) -> np.ndarray:
        return self._place(mask, box, 0, cv2.INTER_NEAREST)


def seeded_usaugment(cls: type) -> type:
    """A ``usaugment`` transform that draws from the pipeline's seeded RNG and needs no ``scan_mask``.

    usaugment draws from the global ``random`` / ``np.random`` and reads a ``scan_mask`` target;
    the wrapper seeds both from the transform's own generator for the call (restoring them
    after), uses the whole frame as the scan region, and returns the input unchanged where the
    transform's output is not finite.
    """

    class Seeded(cls):  # type: ignore[misc, valid-type]
        def get_params_dependent_on_data(self, params: dict[str, Any], data: dict[str, Any]) -> dict[str, Any]:
            mask = data.get("scan_mask")
            shape = params["shape"][:2]
            return {"scan_mask": np.ones(shape, np.uint8) if mask is None else mask,
                    "seed": self.py_random.randint(0, 2**31 - 1)}

        def apply(self, img: np.ndarray, seed: int = 0, **params: Any) -> np.ndarray:
            py_state, np_state = random.getstate(), np.random.get_state()
            random.seed(seed)
            np.random.seed(seed)
            try:
                out = super().apply(img.astype(np.float32), **params)
                # e.g. SpeckleReduction's bilateral filter with sigma_color = 0: keep the input frame.
                out = out if np.isfinite(out).all() else img
                return np.clip(out, 0, 1).astype(np.float32)
            finally:
                random.setstate(py_state)
                np.random.set_state(np_state)

    Seeded.__name__ = Seeded.__qualname__ = f"usaugment.{cls.__name__}"
    return Seeded


LOCAL_TRANSFORMS = {c.__name__: c for c in (TimeGainCompensation, DepthGain, DynamicRange, SpeckleSize, ScreenCapture)}
