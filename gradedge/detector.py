"""The on-line gradient-bound detector of Section 4.3, in EKF form.

Each valid sample ``z(k+1)`` with its variance ``σ_r²(k+1)`` goes through:

1. Prediction (Eqs. 6–7), once per bound: ``x̂±(k+1|k) = F±(x̂(k|k))``,
   ``P±(k+1|k) = ∇F± P(k|k) ∇F±ᵀ`` — no process noise (footnote 3).
2. Footnote 4: a singular bound (its line parallel to the next ray, or meeting it
   behind the sensor) puts the gate's far side at ``range_max``; both singular opens
   the gate to ``[range_min, range_max]``.
3. Innovation (Eqs. 8–9): ``v = 0`` inside ``[lower, upper]`` of the two predicted
   ranges, else the distance from z to the nearer bound.  (Eq. 9 as printed takes the
   min of two signed differences; the distance outside the interval is what is meant.)
4. Eq. 10: ``s = σ_r² + C P Cᵀ`` with the P of the nearer bound; Eq. 11: ``D = v²/s``.
   ``D > gate`` notes a ``gradient`` feature at this sample, the moment it arrives.
5. Otherwise the EKF cycle continues (step 4 of Section 4.3, not spelled out in the
   paper): a standard update with the measurement residual ``z − C x̂(k+1|k)``,
   ``K = P Cᵀ s⁻¹``, ``P ← (I − K C) P`` — of each bound's own state (the default,
   Eq. 5 read literally) or of the nearer-bound hypothesis only (the notes' reading);
   see :class:`GradientEdgeDetector` for the measured difference.  Never the raw z
   (the bounds would follow the noise), never skipped when v = 0 (the state would
   drift onto its own bounds).

Start-up (footnote 2 and the restart rule): a track starts from three samples, the
first being the one that broke the previous gate.  The state is initialised to those
ranges with ``P = diag(σ_r²)``; a first gate at up to ±90° is accepted, as the paper
says, and tightens on the following samples.  So that an edge inside those three
samples is not swallowed (the far side of a trunk a few samples wide), the third
sample is checked against the Eq. 1 plane through the first two, propagated with the
same variances, and the gate; breaking it notes a ``gradient`` feature and restarts
the track there.  This check is our addition, not the paper's.

Invalid samples (REP 117 values, outside ``[range_min, range_max]``, variance not
finite or ≤ 0) never raise: the first one after a valid sample gives a ``gap`` event
and ends the track; the first valid sample after them gives a ``resume`` event and
starts a new one.

The class keeps Python floats and writes the 3×3 algebra out, using the shift
structure of ∇F, because the per-sample step is the hot path; the vectorised
functions of :mod:`gradedge.model` are the reference it is tested against.

Compiled kernel: when the optional C extension :mod:`gradedge._kernel` is built, the
public detector classes run their ``update``/``feed``/``run`` in it (``kernel="auto"``,
the default); it is an exact port of the Python methods here, with bit-identical
events and traces, which stay the reference (``kernel="python"``) and the fallback.
:data:`gradedge.KERNEL` says which one ``"auto"`` picks: ``"c"`` or ``"python"`` (also
``"python"`` when the environment sets ``GRADEDGE_KERNEL=python``; see
:mod:`gradedge.stream`, the stream plumbing every detector shares).  A subclass that
overrides a step method runs in Python; the unscented detector, which overrides
``_predict``, has its own kind in the kernel (see :mod:`gradedge.unscented`).
"""

from __future__ import annotations

import math

from gradedge.model import bound_parts, plane_and_gradient
from gradedge.stream import NO_GATE, START, TRACK, Detector

__all__ = ["GradientEdgeDetector"]

_NAN = math.nan


class GradientEdgeDetector(Detector):
    """On-line surface discontinuity detector of Adams (Sections 2–4), EKF form.

    Parameters
    ----------
    angle_increment : float
        γ, the bearing step between samples (rad), in (0, π/6).
    gate : float
        Threshold on D = v²/s (Eq. 11).  Default 16 (a 4σ gate), not the paper's 9
        (3σ): chosen on ``benchmarks/gate.py``'s sweep of 4–25 (two scenes, three
        seeds, noisy rooms).  Against 9 it keeps the features found again from every
        pose beyond the free sky edges (the gain; one chance group fewer at most)
        and the recall within 0.01, raises precision by 0.06–0.07, finds more
        corners of a room at 3 cm noise and gives about 20× fewer false features on
        its flat walls.  Pass ``gate=9.0`` for the paper's setting.
    range_min, range_max : float
        Sensor limits (m).  Samples outside are invalid; singular bounds lie on them.
    update : {"both", "nearer"}
        How the EKF cycle continues after an accepted sample.

        * ``"both"`` (default): Eq. 5 read literally, ``x±(k+1) = F±(x±(k))``: two
          states, each propagated by its own model (Eq. 7 with its own Jacobian) and
          updated with every accepted z, as Fig. 7's "updated state estimates of the
          range bounds" x₃±(k+1|k+1) also suggests.
        * ``"nearer"``: the reading of ``notes/reading-the-paper.md``: one state; the
          hypothesis whose bound is nearer to z is updated and becomes x̂(k+1|k+1) for
          both bounds.

        Why the default differs from the notes (measured on a noisy plane by
        ``benchmarks/detector.py``, which prints the figures): with ``"nearer"`` the
        false-alarm rate at gate 9 is well above the Gaussian tail, the excess lying
        in the first hundred or few hundred samples of a track, while the state is
        still settling, and fading to near the Gaussian rate later, so it is not an
        overconfidence that grows along a track; the NIS of both bounds is above 1.  With ``"both"`` the d⁻ filter is consistent (NIS distributed as
        χ²₁) at every noise level and the false-alarm rate stays at or below the
        Gaussian tail at every track position.  Its gate is not wider: median widths
        are about the same for both rules, also at the samples where only
        ``"nearer"`` raises an alarm.  The d⁺ filter (constant change of gradient) is
        the less linear model; its NIS has a heavy tail (mean above 1 from 1 cm noise,
        median near χ²₁'s), which widens its side of the gate.  Corners of a noisy
        room are found about equally often by both rules.

    Use :meth:`update` per sample or :meth:`feed` per chunk; any chunking of a stream
    gives the same events.  See the module docstring for the cycle.

    ``kernel`` ({"auto", "python", "c"}) picks the compiled kernel or this Python
    reference (same events and traces, bit for bit); see the module docstring.
    """

    name = "gradient"
    UPDATES = ("nearer", "both")
    _KERNEL_METHODS = Detector._KERNEL_METHODS + ("_predict", "_update", "_carry", "_start_track")

    def __init__(self, angle_increment, gate=16.0, range_min=0.0, range_max=math.inf, update="both",
                 kernel="auto"):
        if update not in self.UPDATES:
            raise ValueError(f"update must be one of {self.UPDATES}, got {update!r}")
        self.update_rule = update
        use_c = self._select_kernel(kernel, GradientEdgeDetector)
        super().__init__(angle_increment, gate, range_min, range_max)
        self._c1 = math.cos(self.angle_increment)
        self._c2 = math.cos(2.0 * self.angle_increment)
        if use_c:
            self._attach_kernel("gradient", self._c1, self._c2, self.gate, self._sqrt_gate,
                                self.range_min, self.range_max, update)

    def config(self) -> dict:
        return {**super().config(), "update": self.update_rule}

    def _reset_track(self):
        # x̂±(k|k) as 3-tuples (m) and P±(k|k) as 3×3 tuples of tuples (m²), one pair
        # per bound; under the "nearer" rule both names hold the same pair.
        self._minus = None
        self._plus = None
        self._start = []  # (z, var) of the samples that start the next track

    # -- prediction (Eqs. 6–7), one hypothesis ------------------------------------
    def _predict(self, which, x, P):
        """x̂±(k+1|k), P±(k+1|k), or None where the bound is singular (footnote 4)."""
        num, den, dn, dd = bound_parts(which, x[0], x[1], x[2], self._c1, self._c2)
        if den == 0.0:
            return None
        f = num / den  # Eqs. 2–3
        if not (0.0 < f < math.inf):
            return None
        den2 = den * den
        if not 0.0 < den2 < math.inf:
            return None  # so close to a pole that the Jacobian under- or overflows
        g0 = (dn[0] * den - num * dd[0]) / den2
        g1 = (dn[1] * den - num * dd[1]) / den2
        g2 = (dn[2] * den - num * dd[2]) / den2
        # Eq. 7 with ∇F = [[0,1,0],[0,0,1],[g0,g1,g2]]: the old (x2, x3) block shifts
        # up and h = P g fills the new last row and column.
        h1 = P[1][0] * g0 + P[1][1] * g1 + P[1][2] * g2
        h2 = P[2][0] * g0 + P[2][1] * g1 + P[2][2] * g2
        h0 = P[0][0] * g0 + P[0][1] * g1 + P[0][2] * g2
        q = g0 * h0 + g1 * h1 + g2 * h2
        if not (math.isfinite(h0) and math.isfinite(h1) and math.isfinite(h2) and math.isfinite(q)):
            return None  # an overflowed covariance (a huge variance carried in): singular too
        Pp = ((P[1][1], P[1][2], h1), (P[2][1], P[2][2], h2), (h1, h2, q))
        return (x[1], x[2], f), Pp

    def _track(self, k, z, var):
        if self._minus is None:
            return self._start_track(k, z, var)
        minus = self._predict("minus", *self._minus)
        plus = self._predict("plus", *self._plus)
        if minus is None and plus is None:
            # Both singular: the gate is the sensor's whole range; carry z in.
            self._minus = self._carry(self._minus, z, var)
            self._plus = self._minus if self.update_rule == "nearer" else self._carry(self._plus, z, var)
            return None, (0.0, self.range_min, self.range_max, self.range_max, self.range_max, _NAN, _NAN, TRACK)
        # The innovation variance of each bound, Eq. 10 (C P Cᵀ is the last diagonal entry).
        s_m = var + max(minus[1][2][2], 0.0) if minus is not None else _NAN
        s_p = var + max(plus[1][2][2], 0.0) if plus is not None else _NAN
        d_m = minus[0][2] if minus is not None else self.range_max
        d_p = plus[0][2] if plus is not None else self.range_max
        if minus is None or plus is None:
            # One singular: the gate runs from the finite bound out to range_max.
            finite, s_f = (plus, s_p) if minus is None else (minus, s_m)
            low_d, low_s, low_h = finite[0][2], s_f, finite
            high_d, high_s, high_h = self.range_max, _NAN, None
        elif d_m <= d_p:
            low_d, low_s, low_h, high_d, high_s, high_h = d_m, s_m, minus, d_p, s_p, plus
        else:
            low_d, low_s, low_h, high_d, high_s, high_h = d_p, s_p, plus, d_m, s_m, minus
        lower = low_d - self._sqrt_gate * math.sqrt(low_s)
        upper = high_d + self._sqrt_gate * math.sqrt(high_s) if high_h is not None else self.range_max
        # Eqs. 8–9: zero inside the interval, else the distance to the nearer bound.
        if z < low_d:
            v, s, nearer = low_d - z, low_s, low_h
        elif z > high_d:
            v, s, nearer = z - high_d, high_s, high_h
        else:
            v = 0.0
            if high_h is None or z - low_d <= high_d - z:
                s, nearer = low_s, low_h
            else:
                s, nearer = high_s, high_h
        D = v * v / s  # Eq. 11
        trace = (D, lower, upper, d_m, d_p, s_m, s_p, TRACK)
        if not math.isfinite(D) or not math.isfinite(lower):
            # Overflow in the closed forms (absurd ranges): start afresh from z.
            self._reset_track()
            self._start = [(z, var)]
            return None, NO_GATE
        if D > self.gate:
            self._reset_track()
            self._start = [(z, var)]
            return self._feature(k, z, D), trace
        if self.update_rule == "nearer":
            self._minus = self._plus = self._update(nearer, z, var)
        else:
            self._minus = self._update(minus, z, var) if minus is not None else self._carry(self._minus, z, var)
            self._plus = self._update(plus, z, var) if plus is not None else self._carry(self._plus, z, var)
        return None, trace

    @staticmethod
    def _carry(estimate, z, var):
        """Shift z into a state that has no finite prediction: the new range is known
        only through its own variance."""
        x, P = estimate
        return (x[1], x[2], z), ((P[1][1], P[1][2], 0.0), (P[2][1], P[2][2], 0.0), (0.0, 0.0, var))

    # -- the EKF update of the nearer-bound hypothesis ---------------------------------
    @staticmethod
    def _update(hypothesis, z, var):
        """x̂(k+1|k+1), P(k+1|k+1) from a predicted hypothesis and the sample."""
        (x0, x1, x2), Pp = hypothesis
        s = var + max(Pp[2][2], 0.0)
        k0, k1, k2 = Pp[0][2] / s, Pp[1][2] / s, Pp[2][2] / s  # K = P Cᵀ s⁻¹
        r = z - x2  # residual z − C x̂(k+1|k)
        x = (x0 + k0 * r, x1 + k1 * r, x2 + k2 * r)
        # P ← (I − K C) P = P − K Kᵀ s, written out: symmetric, six distinct entries.
        p01 = Pp[0][1] - k0 * k1 * s
        p02 = Pp[0][2] - k0 * k2 * s
        p12 = Pp[1][2] - k1 * k2 * s
        return x, ((Pp[0][0] - k0 * k0 * s, p01, p02),
                   (p01, Pp[1][1] - k1 * k1 * s, p12),
                   (p02, p12, Pp[2][2] - k2 * k2 * s))

    def _start_track(self, k, z, var):
        start = self._start
        if len(start) < 2:
            start.append((z, var))
            return None, NO_GATE
        (z0, v0), (z1, v1) = start
        trace = NO_GATE
        plane = plane_and_gradient(z0, z1, self._c1)
        if plane is not None:
            # Eq. 1 through the first two samples, its variance propagated to first order.
            p, dp0, dp1 = plane
            s = var + dp0 * dp0 * v0 + dp1 * dp1 * v1
            D = (z - p) * (z - p) / s
            if math.isfinite(D):
                half = self._sqrt_gate * math.sqrt(s)
                trace = (D, p - half, p + half, p, p, s, s, START)
                if D > self.gate:
                    self._start = [(z, var)]
                    return self._feature(k, z, D), trace
        self._minus = self._plus = ((z0, z1, z), ((v0, 0.0, 0.0), (0.0, v1, 0.0), (0.0, 0.0, var)))
        self._start = []
        return None, trace
