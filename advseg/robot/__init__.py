"""Robot probe repositioning: frames, transverse-search localisation, Eq. (6) and simulated trials."""

from .frames import ProbeCalibration
from .localize import FAILURES, Line3D, NeedleNotFound, fit_needle_3d, short_line_point
from .reposition import Adjustment, eq6, eq6_as_printed, plane_errors, reposition

__all__ = ["ProbeCalibration", "FAILURES", "Line3D", "NeedleNotFound", "fit_needle_3d", "short_line_point", "Adjustment", "eq6",
           "eq6_as_printed", "plane_errors", "reposition"]
