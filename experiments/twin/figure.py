"""What the twin's figure shows (:func:`gradedge.experiments.viz.twin_plot.plot_twin_scan`), computed here."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TwinScanView", "twin_scan_view", "FIGURE_DETECTORS"]

#: The two detectors the figure shows.
FIGURE_DETECTORS = ("gradient", "range_jump")


@dataclass(frozen=True, eq=False)
class TwinScanView:
    """One held-out scan and its twin: ``bearings`` (n,) rad in the sensor frame, ``real`` and
    ``sim`` (n,) ranges (m, +inf no return), ``features`` name -> (real indices, twin indices),
    ``jumps`` (k,) beams i with a jump between i and i+1 in the real scan, ``index`` its log index."""

    index: int
    bearings: np.ndarray
    real: np.ndarray
    sim: np.ndarray
    features: dict
    jumps: np.ndarray


def twin_scan_view(twin, names=FIGURE_DETECTORS, seed: int = 0) -> TwinScanView:
    """The held-out scan whose median |r_sim − r_real| is the median of all scans' (a typical
    one, chosen without looking at the detectors), with ``names``' features."""
    from gradedge.experiments.config import DetectorConfig
    from gradedge.experiments.twin.detectors import scan_features
    from gradedge.experiments.twin.fit import JUMP_M

    test, real, sim = twin.test, twin.test.ranges, twin.test_sim
    both = np.isfinite(real) & np.isfinite(sim)
    d = np.where(both, np.abs(sim - np.where(both, real, 0.0)), np.nan)
    with np.errstate(all="ignore"):
        per = np.array([np.nanmedian(row) if np.isfinite(row).any() else np.inf for row in d])
    order = np.argsort(per, kind="stable")
    k = int(order[np.sum(np.isfinite(per)) // 2])
    one = test.subset(np.array([k]))
    feats = {}
    for name in names:
        det = DetectorConfig(name=name)
        fr = scan_features(one, real[k:k + 1], det, seed)[0][0]
        fs = scan_features(one, sim[k:k + 1], det, seed)[0][0]
        feats[name] = (fr, fs)
    r = np.where(np.isfinite(real[k]), real[k], np.inf)
    with np.errstate(invalid="ignore"):
        jumps = np.flatnonzero((np.abs(np.diff(r)) > JUMP_M) | (np.isfinite(r[1:]) != np.isfinite(r[:-1])))
    return TwinScanView(int(test.index[k]), test.bearings, real[k].copy(), sim[k].copy(), feats, jumps)
