"""The range-jump baseline: a feature where consecutive valid ranges differ by more
than ``gate`` (on-line)."""

from __future__ import annotations

import math

import numpy as np

from gradedge.stream import NO_GATE, TRACK, Detector

__all__ = ["RangeJumpDetector"]

_NAN = math.nan


class RangeJumpDetector(Detector):
    """Range jump: a feature at sample k+1 when ``|r(k+1) − r(k)|`` exceeds ``gate``.

    The simplest detector of all, and on-line: each valid sample is compared with the
    valid sample just before it (none after a gap or at the start of a stream).

    Parameters
    ----------
    angle_increment : float
        γ (rad), in (0, π/6); not used by the test, validated like the core's.
    gate : float or None
        The threshold.  Absolute (default): ``D = |r(k+1) − r(k)|`` (m), default
        0.5 m.  Relative: ``D = |r(k+1) − r(k)| / max(r(k), r(k+1)) = 1 − r_near/r_far``
        (dimensionless, in [0, 1], 0 for two zero ranges), default 0.1; must be < 1.
        Dividing by the larger range keeps D bounded at any range, zero included.
    range_min, range_max : float
        Sensor limits (m).
    relative : bool
        Use the relative form.

    Traces: ``lower``/``upper`` the ranges of sample k+1 that would not be a jump
    (``r(k) ∓ gate``, or ``r(k)(1 − gate)`` and ``r(k)/(1 − gate)``),
    ``d_minus = d_plus = r(k)``.
    """

    name = "range_jump"
    kinds = ("jump",)

    def __init__(self, angle_increment, gate=None, range_min=0.0, range_max=math.inf, relative=False):
        if not isinstance(relative, (bool, np.bool_)):
            raise ValueError(f"relative must be True or False, got {relative!r}")
        self.relative = bool(relative)
        if gate is None:
            gate = 0.1 if self.relative else 0.5
        super().__init__(angle_increment, gate, range_min, range_max)
        if self.relative and not self.gate < 1.0:
            raise ValueError(f"gate must be < 1 for a relative jump (D ≤ 1 always), got {gate!r}")

    def config(self) -> dict:
        return {**super().config(), "relative": self.relative}

    def _reset_track(self):
        self._prev = None  # r(k) of the last valid sample of this run (m)

    def _track(self, k, z, var):
        prev, self._prev = self._prev, z
        if prev is None:
            return None, NO_GATE
        if self.relative:
            far = max(prev, z)
            D = abs(z - prev) / far if far > 0.0 else 0.0
            lower, upper = prev * (1.0 - self.gate), prev / (1.0 - self.gate)
        else:
            D = abs(z - prev)  # both in [0, max float]: no overflow
            lower, upper = prev - self.gate, prev + self.gate
        trace = (D, lower, upper, prev, prev, _NAN, _NAN, TRACK)
        if D > self.gate:
            return self._feature(k, z, D, "jump"), trace
        return None, trace
