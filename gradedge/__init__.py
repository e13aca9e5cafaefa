"""gradedge: on-line gradient-based surface discontinuity detection.

Implements M. D. Adams, "On-Line Gradient Based Surface Discontinuity Detection for
Outdoor Scanning Range Sensors".  The core is numpy only: no simulator, no files,
no printing.  :data:`KERNEL` is ``"c"`` when the optional compiled kernel
(:mod:`gradedge._kernel`) runs the gradient and planar detectors, else ``"python"``.
"""

from gradedge.api import DETECTORS, detect, detect_scan, make_detector
from gradedge.controls import NullDetector, RandomDetector
from gradedge.detector import GradientEdgeDetector
from gradedge.errors import GradedgeError, PluginError, UnknownDetectorError
from gradedge.events import EVENT_KINDS, FEATURE_KINDS, STREAM_KINDS, DetectionResult, Event, Trace
from gradedge.multiring import ParallelRingStreams, RingStreams
from gradedge.noise import NoiseEstimate, estimate_range_sigma
from gradedge.planar import PlanarEdgeDetector
from gradedge.plugin import available_detectors, resolve_detector
from gradedge.scan import Scan
from gradedge.stream import KERNEL, KERNELS, Detector
from gradedge.unscented import UnscentedGradientDetector

__all__ = [
    "Scan", "Event", "DetectionResult", "Trace", "EVENT_KINDS", "FEATURE_KINDS", "STREAM_KINDS",
    "Detector", "resolve_detector", "available_detectors", "PluginError", "UnknownDetectorError",
    "GradientEdgeDetector", "UnscentedGradientDetector", "PlanarEdgeDetector", "NullDetector", "RandomDetector",
    "DETECTORS", "make_detector", "detect", "detect_scan", "KERNEL", "KERNELS",
    "RingStreams", "ParallelRingStreams",
    "NoiseEstimate", "estimate_range_sigma", "GradedgeError",
]
__version__ = "0.1.0"
