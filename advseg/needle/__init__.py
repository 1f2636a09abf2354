"""DetectedNeedle line and tip from masks, the paper's metrics, and the misalignment monitor."""

from .determination import DetectedNeedle, DetectionConfig, find_needle
from .metrics import evaluate_frame, summarise
from .monitor import MisalignmentMonitor, MonitorConfig, MonitorState

__all__ = ["DetectedNeedle", "DetectionConfig", "find_needle", "evaluate_frame", "summarise", "MisalignmentMonitor",
           "MonitorConfig", "MonitorState"]
