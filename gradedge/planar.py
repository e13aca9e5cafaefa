"""The author's earlier planar-surface filter (Section 2, ref. [7]): the baseline.

Two states ``x(k) = (d_i, d_{i+1})``; Eq. 1 as the model,
``x(k+1) = (x2, x1 x2 / (2 x1 cos γ − x2))``; one prediction per sample, so the
innovation is the plain residual ``v = z − C x̂(k+1|k)`` with ``C = [0 1]``, then the
same Eqs. 10–11 and EKF update as the gradient detector.  A track starts from two
samples (the first is the one that broke the gate).  A singular prediction (the
plane parallel to the next ray or behind the sensor) opens the gate to the sensor's
range, as footnote 4 says.

Like the gradient detector it runs on the compiled kernel when that is built
(``kernel="auto"``, see :mod:`gradedge.stream`); this class is the reference.
"""

from __future__ import annotations

import math

from gradedge.stream import NO_GATE, TRACK, Detector
from gradedge.model import plane_and_gradient

__all__ = ["PlanarEdgeDetector"]


class PlanarEdgeDetector(Detector):
    """Planar-surface edge detector (Eq. 1 as a two-state EKF), same interface as
    :class:`~gradedge.detector.GradientEdgeDetector`."""

    name = "planar"

    def __init__(self, angle_increment, gate=9.0, range_min=0.0, range_max=math.inf, kernel="auto"):
        use_c = self._select_kernel(kernel, PlanarEdgeDetector)
        super().__init__(angle_increment, gate, range_min, range_max)
        self._c1 = math.cos(self.angle_increment)
        if use_c:
            self._attach_kernel("planar", self._c1, self._c1, self.gate, self._sqrt_gate, self.range_min,
                                self.range_max)

    def _reset_track(self):
        self._x = None  # (d_i, d_{i+1}) (m)
        self._P = None  # 2×2 (m²)
        self._start = None

    def _track(self, k, z, var):
        if self._x is None:
            if self._start is None:
                self._start = (z, var)
                return None, NO_GATE
            z0, v0 = self._start
            self._x, self._P, self._start = (z0, z), ((v0, 0.0), (0.0, var)), None
            return None, NO_GATE
        (x1, x2), P = self._x, self._P
        plane = plane_and_gradient(x1, x2, self._c1)  # Eq. 1
        if plane is None:
            self._x, self._P = (x2, z), ((P[1][1], 0.0), (0.0, var))
            return None, (0.0, self.range_min, self.range_max, self.range_max, self.range_max, math.nan, math.nan, TRACK)
        f, g0, g1 = plane
        # Eq. 7 with ∇F = [[0, 1], [g0, g1]].
        h0 = P[0][0] * g0 + P[0][1] * g1
        h1 = P[1][0] * g0 + P[1][1] * g1
        q = max(g0 * h0 + g1 * h1, 0.0)
        s = var + q  # Eq. 10
        v = z - f
        D = v * v / s  # Eq. 11
        half = self._sqrt_gate * math.sqrt(s)
        trace = (D, f - half, f + half, f, f, s, s, TRACK)
        if not math.isfinite(D):
            self._reset_track()
            self._start = (z, var)
            return None, NO_GATE
        if D > self.gate:
            self._reset_track()
            self._start = (z, var)
            return self._feature(k, z, D), trace
        Pp = ((P[1][1], h1), (h1, q))
        k0, k1 = Pp[0][1] / s, Pp[1][1] / s
        self._x = (x2 + k0 * v, f + k1 * v)
        self._P = ((Pp[0][0] - k0 * k0 * s, Pp[0][1] - k0 * k1 * s), (Pp[1][0] - k1 * k0 * s, Pp[1][1] - k1 * k1 * s))
        return None, trace
