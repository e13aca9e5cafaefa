"""The adaptive breakpoint detector of Borges & Aldon (2004), on-line.

Reference: G. A. Borges and M.-J. Aldon, "Line extraction in 2D range images for
mobile robotics", J. Intelligent and Robotic Systems 40(3), 267–297, 2004 (Sect. 3.1,
the adaptive breakpoint detector).
"""

from __future__ import annotations

import math

from gradedge.baselines.common import check_number, finite_or_big
from gradedge.stream import NO_GATE, TRACK, Detector

__all__ = ["BreakpointDetector"]

_NAN = math.nan


class BreakpointDetector(Detector):
    """Adaptive breakpoint detector of Borges & Aldon (2004), Sect. 3.1, on-line.

    Consecutive valid samples k, k+1 are separated (a feature at k+1) when the
    Euclidean distance between their points exceeds

        D_max = r(k) · sin Δφ / sin(λ − Δφ) + 3 σ_r          (Borges & Aldon's D_max)

    with Δφ = γ.  The first term is the distance from p_k to ray k+1 along a line that
    makes the angle λ with ray k: a surface seen at a grazing angle below λ is taken
    for a break.  Borges & Aldon use one σ_r for the sensor; here every sample has
    its own variance, and σ_r is the larger of the two standard deviations,
    ``sqrt(max(σ_r²(k), σ_r²(k+1)))``, so the test is symmetric in the two samples.

    The statistic is ``D = ‖p(k+1) − p(k)‖ / D_max`` and the feature is ``D > gate``;
    ``gate = 1`` (default) is Borges & Aldon's rule.  An astronomically large D is
    saturated at the largest float, so ``Event.D`` stays finite.

    Parameters
    ----------
    angle_increment : float
        γ = Δφ (rad), in (0, π/6).
    gate : float
        Threshold on D (dimensionless), default 1.
    range_min, range_max : float
        Sensor limits (m).
    incidence_limit : float or None
        λ (rad), in (γ, π/2].  Default (None) 10° (Borges & Aldon), or, for a bearing
        step of 10° or more where 10° is no limit, midway between γ and 90°.
    sigma_factor : float
        The 3 of 3σ_r, ≥ 0.

    Traces: ``lower``/``upper`` the ranges on ray k+1 within ``gate·D_max`` of p(k)
    (``r(k) cos γ ∓ sqrt((gate·D_max)² − (r(k) sin γ)²)``; both equal to
    ``r(k) cos γ`` if no range is that close), ``d_minus = d_plus = r(k)``.
    """

    name = "breakpoint"
    kinds = ("jump",)

    def __init__(self, angle_increment, gate=1.0, range_min=0.0, range_max=math.inf,
                 incidence_limit=None, sigma_factor=3.0):
        super().__init__(angle_increment, gate, range_min, range_max)
        gamma = self.angle_increment
        if incidence_limit is None:
            # a default the caller never set must not fail on a coarse scanner
            incidence_limit = math.radians(10.0) if gamma < math.radians(10.0) else (gamma + math.pi / 2) / 2
        self.incidence_limit = check_number("incidence_limit", incidence_limit, low=gamma, high=math.pi / 2,
                                       high_open=False)
        self.sigma_factor = check_number("sigma_factor", sigma_factor, low=0.0, low_open=False)
        self._sin, self._cos = math.sin(gamma), math.cos(gamma)
        self._ratio = self._sin / math.sin(self.incidence_limit - gamma)

    def config(self) -> dict:
        return {**super().config(), "incidence_limit": self.incidence_limit, "sigma_factor": self.sigma_factor}

    def _reset_track(self):
        self._prev = None  # (r(k), σ_r²(k)) of the last valid sample of this run

    def _track(self, k, z, var):
        prev, self._prev = self._prev, (z, var)
        if prev is None:
            return None, NO_GATE
        rk, vk = prev
        # Borges & Aldon: D_max = r_k sin Δφ / sin(λ − Δφ) + 3σ_r
        d_max = rk * self._ratio + self.sigma_factor * math.sqrt(max(vk, var))
        # ‖p(k+1) − p(k)‖ in the frame of ray k; hypot cannot overflow here
        gap = math.hypot(z * self._cos - rk, z * self._sin)
        if d_max > 0.0:
            D = gap / d_max
        else:  # r(k) = 0 and sigma_factor = 0
            D = 0.0 if gap == 0.0 else math.inf
        D = finite_or_big(D)
        radius, a, centre = self.gate * d_max, rk * self._sin, rk * self._cos
        half2 = (radius - a) * (radius + a)
        if half2 >= 0.0:  # False for NaN (inf − inf) as well
            half = math.sqrt(half2)
            lower, upper = centre - half, centre + half
        else:
            lower = upper = centre
        trace = (D, lower, upper, rk, rk, _NAN, _NAN, TRACK)
        if D > self.gate:
            return self._feature(k, z, D, "jump"), trace
        return None, trace
