"""gradedge: on-line gradient-based surface discontinuity detection.

Implements M. D. Adams, "On-Line Gradient Based Surface Discontinuity Detection for
Outdoor Scanning Range Sensors".  The core is numpy only: no simulator, no files,
no printing.
"""

from gradedge.events import EVENT_KINDS, DetectionResult, Event
from gradedge.scan import Scan

__all__ = ["Scan", "Event", "DetectionResult", "EVENT_KINDS"]
__version__ = "0.1.0"
