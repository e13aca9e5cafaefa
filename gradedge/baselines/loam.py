"""LOAM's edge points: the curvature baseline (whole-scan).

References: J. Zhang and S. Singh, "LOAM: Lidar Odometry and Mapping in Real-time",
RSS 2014 (Sect. V-A, Eq. 1), and its public ``scanRegistration`` code
(loam_velodyne); T. Shan and B. Englot, "LeGO-LOAM", IROS 2018, for the
range-difference occlusion test.
"""

from __future__ import annotations

import math

import numpy as np

from gradedge.baselines.common import ScanDetector, check_integer, check_number
from gradedge.stream import validate_config

__all__ = ["curvature", "CurvatureDetector"]


def curvature(ranges, valid, angle_increment, neighbours=5) -> np.ndarray:
    """LOAM smoothness, Zhang & Singh (2014) Eq. 1, of each sample.

    ``c_i = ‖Σ_{j∈S} (X_i − X_j)‖ / (|S| · ‖X_i‖)`` with S the ``neighbours`` samples
    on each side of i (|S| = 2·neighbours).  Dimensionless and scale-invariant, so it
    is computed on points scaled by the largest valid range (no overflow).

    ranges : (n,) float (m); valid : (n,) bool.  Returns (n,) float, NaN where i or any
    sample of its window is invalid, the window leaves the scan, or ``r_i = 0``.
    """
    r = np.asarray(ranges, dtype=np.float64)
    n, K = r.size, int(neighbours)
    c = np.full(n, np.nan)
    if n < 2 * K + 1 or not valid.any():
        return c
    scale = float(np.max(r[valid]))
    scale = scale if scale > 0.0 else 1.0
    rs = np.where(valid, r, 0.0) / scale
    phi = np.arange(n) * angle_increment
    x, y = rs * np.cos(phi), rs * np.sin(phi)
    win = np.lib.stride_tricks.sliding_window_view
    ok = win(valid, 2 * K + 1).all(axis=1)
    mid = slice(K, n - K)
    # Σ_{j≠i} (X_i − X_j) = (2K+1) X_i − Σ_window X_j
    sx = (2 * K + 1) * x[mid] - win(x, 2 * K + 1).sum(axis=1)
    sy = (2 * K + 1) * y[mid] - win(y, 2 * K + 1).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        cm = np.hypot(sx, sy) / (2 * K * rs[mid])  # Eq. 1
    cm[~ok | ~np.isfinite(cm)] = np.nan
    c[mid] = cm
    return c


class CurvatureDetector(ScanDetector):
    """LOAM-style edge points (Zhang & Singh 2014, Sect. V-A), whole-scan.

    1. The smoothness ``c`` of every sample from its ±5 neighbours, LOAM's Eq. 1
       normalised by range (:func:`curvature`).  ``D = c``; samples within 5 of a
       gap or of the scan's ends have none (LOAM skips the first and last 5 points of
       a ring too).
    2. Exclusions (LOAM Sect. V-A and Fig. 4, as its ``scanRegistration`` does):

       * *occluded*: where two consecutive valid samples differ in range by more
         than ``occlusion_gap``, the 6 samples on the far side (the jump's far
         sample and 5 beyond) — provided the two rays are within 0.1 rad, as LOAM
         checks (true for γ < 5.7°).  LOAM's code tests the Euclidean gap
         (> √0.1 m); we test the range difference, as LeGO-LOAM does (0.3 m), so
         that the lateral spacing r·γ of distant points is not taken for occlusion.
       * *near-parallel*: a sample whose gaps to both neighbours exceed
         ``r·2 sin(γ/2) / cos(max_incidence)``, i.e. a surface seen beyond
         ``max_incidence`` from its normal.  LOAM's code uses a fixed
         ``gap² > 0.0002 r²``, which is this rule at 76° for a VLP-16 at 0.2° but
         excludes every point of a 1° scanner; written with γ it means the same at
         any resolution.  Default 75°.
       * *neighbours of a selected point*: up to 5 on each side, stopping at a gap
         wider than ``neighbour_gap`` (LOAM's squared 0.05 m², i.e. 0.224 m).
    3. The scan is cut into ``round(sectors_per_turn · n γ / 2π)`` (≥ 1) sectors of
       equal sample count (LOAM: 6 per ring, 4 per 180° scan in the paper).  In each,
       in decreasing c, up to ``max_sharp`` (2) samples not excluded and with
       ``c > gate`` become features.

    Default ``gate``: ``γ``.  For a corner between two planes seen at incidences
    α₁, α₂, Eq. 1 gives ``c ≈ 1.5 γ |u₁/cos α₁ + u₂/cos α₂|`` (u the unit vectors
    along the planes): about 3γ for a right-angle corner seen head-on, 1.7γ for the
    115° corner of the tests, 0.6γ for a 153° one (missed), under 0.1γ on a
    noise-free plane and about ``σ_r / r`` from noise.  LOAM's code threshold 0.1
    is on the *un-normalised* ``‖Σ(X_j − X_i)‖²`` (m²), i.e. ``c > 0.0316 m / r``:
    γ at 7 m for its 0.25° Hokuyo.  A fixed 0.1 on the normalised c would accept
    only jump edges below γ ≈ 2°.

    Parameters
    ----------
    angle_increment : float
        γ (rad), in (0, π/6).
    gate : float or None
        Threshold on c; None gives γ.
    range_min, range_max : float
        Sensor limits (m).
    neighbours : int
        Half-window of Eq. 1, default 5.
    sectors_per_turn : int
        Sectors per 2π of scan, default 6.
    max_sharp : int
        Edge points per sector, default 2.
    occlusion_gap : float
        Range difference (m) that marks the far side occluded, default 0.3.
    max_incidence : float
        Incidence (rad) beyond which a point is on a near-parallel surface, default 75°.
    neighbour_gap : float
        Point gap (m) that stops the suppression of a selected point's neighbours,
        default √0.05.
    """

    name = "curvature"
    kinds = ("corner",)

    def __init__(self, angle_increment, gate=None, range_min=0.0, range_max=math.inf, neighbours=5,
                 sectors_per_turn=6, max_sharp=2, occlusion_gap=0.3, max_incidence=math.radians(75.0),
                 neighbour_gap=math.sqrt(0.05)):
        if gate is None:
            gamma = validate_config(angle_increment, 1.0, range_min, range_max)[0]
            gate = gamma
        super().__init__(angle_increment, gate, range_min, range_max)
        self.neighbours = check_integer("neighbours", neighbours, 1)
        self.sectors_per_turn = check_integer("sectors_per_turn", sectors_per_turn, 1)
        self.max_sharp = check_integer("max_sharp", max_sharp, 1)
        self.occlusion_gap = check_number("occlusion_gap", occlusion_gap, low=0.0)
        self.max_incidence = check_number("max_incidence", max_incidence, low=0.0, high=math.pi / 2)
        self.neighbour_gap = check_number("neighbour_gap", neighbour_gap, low=0.0)

    def config(self) -> dict:
        return {**super().config(), "neighbours": self.neighbours, "sectors_per_turn": self.sectors_per_turn,
                "max_sharp": self.max_sharp, "occlusion_gap": self.occlusion_gap,
                "max_incidence": self.max_incidence, "neighbour_gap": self.neighbour_gap}

    def _detect(self, ranges, variances, valid):
        n, K, gamma = ranges.size, self.neighbours, self.angle_increment
        c = curvature(ranges, valid, gamma, K)
        computable = np.isfinite(c)
        if not computable.any():
            return [], c
        r = np.where(valid, ranges, 0.0)
        phi = np.arange(n) * gamma
        x, y = r * np.cos(phi), r * np.sin(phi)
        gap = np.full(n + 1, np.inf)  # gap[i] = ‖X_i − X_{i−1}‖, inf across invalid samples
        pair = valid[1:] & valid[:-1]
        g = np.hypot(np.diff(x), np.diff(y))
        gap[1:n] = np.where(pair & np.isfinite(g), g, np.inf)
        excluded = np.zeros(n, dtype=bool)
        # occluded: the far side of a range jump (LOAM Fig. 4b)
        if 2.0 * math.sin(gamma / 2) < 0.1:
            dr = np.diff(r)
            for i in np.flatnonzero(pair & (np.abs(dr) > self.occlusion_gap)):
                if r[i] > r[i + 1]:
                    excluded[max(i - K, 0):i + 1] = True
                else:
                    excluded[i + 1:i + K + 2] = True
        # near-parallel surface (LOAM Fig. 4a)
        limit = r * 2.0 * math.sin(gamma / 2) / math.cos(self.max_incidence)
        excluded |= (gap[:n] > limit) & (gap[1:] > limit)
        # sectors over the computable index range, as LOAM's [start + 5, end − 6]
        lo, hi = K, n - K  # half-open
        sectors = max(1, int(round(self.sectors_per_turn * n * gamma / (2 * math.pi))))
        bounds = [lo + (hi - lo) * j // sectors for j in range(sectors + 1)]
        features = []
        for s0, s1 in zip(bounds[:-1], bounds[1:]):
            idx = np.arange(s0, s1)
            idx = idx[computable[idx]]
            picked = 0
            for i in idx[np.argsort(-c[idx], kind="stable")]:
                if c[i] <= self.gate or picked >= self.max_sharp:
                    break
                if excluded[i]:
                    continue
                features.append((int(i), float(c[i])))
                picked += 1
                excluded[i] = True
                for step in (1, -1):  # suppress neighbours up to a wide gap
                    j = i
                    for _ in range(K):
                        nxt = j + step
                        if not 0 <= nxt < n or gap[max(j, nxt)] > self.neighbour_gap:
                            break
                        excluded[nxt] = True
                        j = nxt
        return features, c
