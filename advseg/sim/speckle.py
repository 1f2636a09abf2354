"""Speckle grain of a B-mode frame: the width of its autocorrelation peak.

For fully developed speckle behind a Gaussian point-spread function, the autocovariance of the
envelope has about the PSF's own full width at half maximum, so the measured widths are the PSF
that makes a rendered needle's echo as grainy as the tissue around it.
"""

from __future__ import annotations

import cv2
import numpy as np

DETREND_SIGMA_PX = 10.0  # slow tissue variation removed before the autocorrelation
# Log compression narrows the autocorrelation peak: on gaussian_speckle (FWHM 2-12 px, dynamic range
# 40-80 dB) the measured width is 0.74 +- 0.03 of the PSF's, both axes.
LOG_NARROWING = 0.74


def _half_width(profile: np.ndarray) -> float:
    """Lag (px, interpolated) where a profile falling from 1 at lag 0 first drops below 0.5."""
    below = np.nonzero(profile < 0.5)[0]
    if not len(below):
        return float(len(profile))
    i = int(below[0])
    a, b = profile[i - 1], profile[i]
    return float(i - 1 + (a - 0.5) / (a - b))


def speckle_fwhm_px(image: np.ndarray, detrend_sigma_px: float = DETREND_SIGMA_PX) -> tuple[float, float]:
    """Axial (along rows) and lateral (along columns) FWHM, in pixels, of the frame's speckle autocorrelation."""
    x = np.asarray(image, np.float64)
    x = x - cv2.GaussianBlur(x, (0, 0), detrend_sigma_px)
    rows, cols = x.shape
    f = np.fft.rfft2(x, s=(2 * rows, 2 * cols))  # zero-padded: no wrap-around
    ac = np.fft.irfft2(np.abs(f) ** 2, s=(2 * rows, 2 * cols))
    if ac[0, 0] <= 0:
        return 0.0, 0.0
    ac /= ac[0, 0]
    lags = int(min(rows, cols) // 4)
    return 2 * _half_width(ac[:lags, 0]), 2 * _half_width(ac[0, :lags])


def psf_fwhm_px(image: np.ndarray) -> tuple[float, float]:
    """The point-spread function (axial, lateral FWHM in px) that makes speckle as grainy as the frame's."""
    ax, lat = speckle_fwhm_px(image)
    return ax / LOG_NARROWING, lat / LOG_NARROWING


def gaussian_blur(field: np.ndarray, fwhm_px: tuple[float, float]) -> np.ndarray:
    """Separable Gaussian blur (axial, lateral FWHM in px) of a real or complex field."""
    sy, sx = (max(f, 1e-3) / (2 * np.sqrt(2 * np.log(2))) for f in fwhm_px)

    def one(a: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(np.ascontiguousarray(a, np.float64), (0, 0), sx, sigmaY=sy,
                                borderType=cv2.BORDER_REPLICATE)

    return one(field.real) + 1j * one(field.imag) if np.iscomplexobj(field) else one(field)


def gaussian_speckle(shape: tuple[int, int], fwhm_px: tuple[float, float], rng: np.random.Generator,
                     dynamic_range_db: float = 60.0) -> np.ndarray:
    """Log-compressed 8-bit speckle from complex white scatterers behind a Gaussian PSF of ``fwhm_px``."""
    env = np.abs(gaussian_blur(rng.standard_normal(shape) + 1j * rng.standard_normal(shape), fwhm_px))
    db = 20 * np.log10(env / env.max() + 1e-12)
    return np.clip(255 * (1 + db / dynamic_range_db), 0, 255).astype(np.uint8)
