"""Needle line and tip from masks, the paper's metrics, and the misalignment monitor."""

from .determination import Needle, NeedleConfig, find_needle
from .metrics import evaluate_frame, summarise
from .monitor import MisalignmentMonitor, MonitorConfig, MonitorState

__all__ = ["Needle", "NeedleConfig", "find_needle", "evaluate_frame", "summarise", "MisalignmentMonitor",
           "MonitorConfig", "MonitorState"]
