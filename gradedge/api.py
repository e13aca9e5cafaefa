"""Whole-scan entry points and the registry of detectors by name."""

from __future__ import annotations

from gradedge.arrays import read_only, real_array
from gradedge.baselines import BASELINES
from gradedge.controls import NullDetector, RandomDetector
from gradedge.detector import GradientEdgeDetector
from gradedge.errors import GradedgeError, PluginError
from gradedge.events import DetectionResult
from gradedge.planar import PlanarEdgeDetector
from gradedge.scan import Scan
from gradedge.stream import Detector, plugin_failure
from gradedge.unscented import UnscentedGradientDetector

__all__ = ["DETECTORS", "make_detector", "detect", "detect_scan"]

#: Detector classes by the name used in configs and on the command line: the
#: paper's filter and its variant, the planar filter it grew from, and the
#: detectors users would pick instead (:mod:`gradedge.baselines`), and the two
#: controls every score is checked with (:mod:`gradedge.controls`: ``null`` never
#: fires, ``random`` fires at random valid samples).  Each has its own meaning and
#: default for ``gate``.  Detectors of one's own are not added here: they are found by
#: ``module:Class`` or entry point (:func:`gradedge.plugin.resolve_detector`, which
#: every name goes through; docs/plugins.md).
DETECTORS: dict[str, type[Detector]] = {
    "gradient": GradientEdgeDetector,
    "unscented": UnscentedGradientDetector,
    "planar": PlanarEdgeDetector,
    **BASELINES,
    "null": NullDetector,
    "random": RandomDetector,
}


def make_detector(name: str, angle_increment: float, **config) -> Detector:
    """A fresh detector of the named kind: a built-in name, ``module:Class`` or an
    installed plugin's name (:func:`gradedge.plugin.resolve_detector`); unknown names
    list the known ones."""
    from gradedge.plugin import resolve_detector

    return resolve_detector(name).make(angle_increment, **config)


def detect(ranges, variances, angle_increment, detector: str = "gradient", **config) -> DetectionResult:
    """Run a detector over one whole scan.

    Parameters
    ----------
    ranges, variances : (n,) float
        Ranges (m, REP 117 values allowed) and their variances σ_r² (m²).
    angle_increment : float
        γ (rad).
    detector : str
        A name in :data:`DETECTORS`, ``module:Class`` or a plugin's name
        (:func:`gradedge.plugin.resolve_detector`).
    **config
        ``gate``, ``range_min``, ``range_max``.

    Returns
    -------
    DetectionResult
        The same events an on-line run over the samples returns, plus per-sample
        traces of the gate.
    """
    from gradedge.plugin import resolve_detector

    spec = resolve_detector(detector)
    det = spec.make(angle_increment, **config)
    if spec.origin == "built-in":
        return det.run(ranges, variances)
    # a plugin gets read-only views (one that wrote into them changed the caller's arrays),
    # and what it raises outside step() is named as its failure
    ranges, variances = (read_only(real_array(name, v)) for name, v in (("ranges", ranges),
                                                                         ("variances", variances)))
    if ranges.ndim != 1 or ranges.shape != variances.shape:  # the caller's mistake, not the plugin's
        raise GradedgeError(f"ranges and variances must be 1-D arrays of one length, got shapes {ranges.shape} "
                            f"and {variances.shape}")
    try:
        return det.run(ranges, variances)
    except GradedgeError:
        raise  # named already (a step() that failed, a bad array)
    except (Exception, SystemExit) as exc:
        where = "" if spec.origin == spec.name else f" ({spec.origin})"
        raise PluginError(f"detector {spec.name!r}{where} failed in run(): {plugin_failure(exc)}") from exc



def detect_scan(scan: Scan, detector: str = "gradient", **config) -> DetectionResult:
    """:func:`detect` on a :class:`~gradedge.Scan`, with its increment and limits."""
    config.setdefault("range_min", scan.range_min)
    config.setdefault("range_max", scan.range_max)
    return detect(scan.ranges, scan.variances, scan.angle_increment, detector=detector, **config)
