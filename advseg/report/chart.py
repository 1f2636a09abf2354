"""A small line chart drawn with OpenCV: no matplotlib import (about 1 s of a deployed command's start-up).

For the per-frame plots a streaming verb writes at its end (``predict.py``'s ``length.png``,
``monitor.py``'s ``monitor.png``); figures for papers stay with matplotlib.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

FONT = cv2.FONT_HERSHEY_SIMPLEX
INK = (40, 40, 40)
GRID = (225, 225, 225)
COLOURS = ((180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214))  # BGR: blue, orange, green, red


@dataclass(frozen=True)
class Series:
    """One line of the chart; ``dashed`` draws every other segment."""

    label: str
    y: Sequence[float]
    dashed: bool = False


def nice_ticks(lo: float, hi: float, n: int = 6) -> list[float]:
    """Round tick values covering [lo, hi] (steps of 1, 2 or 5 times a power of ten)."""
    if not math.isfinite(lo) or not math.isfinite(hi):
        return [0.0]
    if hi <= lo:
        hi = lo + 1.0
    raw = (hi - lo) / max(n - 1, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
    first = math.floor(lo / step) * step
    return [round(first + i * step, 10) for i in range(int(math.ceil((hi - first) / step)) + 1)]


def _label(v: float) -> str:
    return f"{v:g}" if abs(v) < 1e5 else f"{v:.2e}"


def line_chart(path: Path, x: Sequence[float], series: Sequence[Series], marks: Sequence[float] = (),
               marks_label: str = "", vline: float | None = None, vline_label: str = "", xlabel: str = "",
               size: tuple[int, int] = (960, 420)) -> None:
    """Write a PNG: ``series`` over ``x``, ``marks`` as red ticks on the x axis, an optional dotted ``vline``."""
    w, h = size
    left, right, top, bottom = 70, 20, 20, 55
    img = np.full((h, w, 3), 255, np.uint8)
    xs = np.asarray(x, float)
    ys = [np.asarray(s.y, float) for s in series]
    finite = np.concatenate([v[np.isfinite(v)] for v in ys] + [np.zeros(1)])
    xt = nice_ticks(float(xs.min()) if xs.size else 0.0, float(xs.max()) if xs.size else 1.0)
    yt = nice_ticks(min(0.0, float(finite.min())), float(finite.max()), 5)
    x0, x1, y0, y1 = xt[0], xt[-1], yt[0], yt[-1]

    def px(xv: np.ndarray | float, yv: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        u = left + (np.asarray(xv, float) - x0) / (x1 - x0) * (w - left - right)
        v = h - bottom - (np.asarray(yv, float) - y0) / (y1 - y0) * (h - top - bottom)
        return u, v

    for t in yt:
        _, v = px(x0, t)
        cv2.line(img, (left, int(v)), (w - right, int(v)), GRID, 1)
        cv2.putText(img, _label(t), (8, int(v) + 5), FONT, 0.45, INK, 1, cv2.LINE_AA)
    for t in xt:
        u, _ = px(t, y0)
        cv2.line(img, (int(u), h - bottom), (int(u), h - bottom + 5), INK, 1)
        text = _label(t)
        tw = cv2.getTextSize(text, FONT, 0.45, 1)[0][0]
        cv2.putText(img, text, (int(u) - tw // 2, h - bottom + 20), FONT, 0.45, INK, 1, cv2.LINE_AA)
    cv2.rectangle(img, (left, top), (w - right, h - bottom), INK, 1)
    if xlabel:
        tw = cv2.getTextSize(xlabel, FONT, 0.5, 1)[0][0]
        cv2.putText(img, xlabel, ((left + w - right - tw) // 2, h - 10), FONT, 0.5, INK, 1, cv2.LINE_AA)
    legend = []
    if vline is not None:
        u, _ = px(vline, y0)
        for v in range(top, h - bottom, 8):
            cv2.line(img, (int(u), v), (int(u), min(v + 3, h - bottom)), (128, 128, 128), 1)
        legend.append((vline_label, (128, 128, 128), "dotted"))
    for i, (s, yv) in enumerate(zip(series, ys)):
        colour = COLOURS[i % len(COLOURS)]
        u, v = px(xs, yv)
        ok = np.isfinite(u) & np.isfinite(v)
        for k in range(len(u) - 1):
            if ok[k] and ok[k + 1] and not (s.dashed and (k // 3) % 2):
                cv2.line(img, (int(round(u[k])), int(round(v[k]))), (int(round(u[k + 1])), int(round(v[k + 1]))),
                         colour, 2, cv2.LINE_AA)
        legend.append((s.label, colour, "dashed" if s.dashed else "solid"))
    for m in marks:
        u, _ = px(m, y0)
        cv2.line(img, (int(u), h - bottom - 12), (int(u), h - bottom), COLOURS[3], 2)
    if marks_label:
        legend.append((marks_label, COLOURS[3], "tick"))
    for i, (text, colour, style) in enumerate(legend):  # top right, one row each
        tw = cv2.getTextSize(text, FONT, 0.45, 1)[0][0]
        ly = top + 18 + 18 * i
        lx = w - right - tw - 50
        if style == "tick":
            cv2.line(img, (lx + 16, ly - 9), (lx + 16, ly + 3), colour, 2)
        else:
            step = 4 if style == "dotted" else 8 if style == "dashed" else 32
            for a in range(lx, lx + 32, step):
                cv2.line(img, (a, ly - 4), (min(a + step // 2 if style != "solid" else a + 32, lx + 32), ly - 4),
                         colour, 2, cv2.LINE_AA)
        cv2.putText(img, text, (lx + 40, ly), FONT, 0.45, INK, 1, cv2.LINE_AA)
    if not cv2.imwrite(str(path), img):
        raise OSError(f"{path}: could not be written")
