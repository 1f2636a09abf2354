"""Robot probe repositioning: frames, transverse-search localisation, Eq. (6) and simulated trials."""

from ..lazy import lazy_exports

_EXPORTS = {
    "ProbeCalibration": ".frames", "FAILURES": ".localize", "Line3D": ".localize", "NeedleNotFound": ".localize",
    "fit_needle_3d": ".localize", "short_line_point": ".localize", "Adjustment": ".reposition", "eq6": ".reposition",
    "eq6_as_printed": ".reposition", "plane_errors": ".reposition", "reposition": ".reposition",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
