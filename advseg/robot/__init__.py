"""Robot probe repositioning: frames, transverse-search localisation, Eq. (6) and simulated trials."""

from .frames import ProbeCalibration
from .localize import Line3D, NeedleNotFound, fit_needle_3d, short_line_point
from .reposition import Adjustment, eq6, eq6_as_printed, plane_errors, reposition

__all__ = ["ProbeCalibration", "Line3D", "NeedleNotFound", "fit_needle_3d", "short_line_point", "Adjustment", "eq6",
           "eq6_as_printed", "plane_errors", "reposition"]
