"""The detectors users would pick instead of the gradient detector (issue 6).

Four baselines, each a :class:`gradedge.Detector`
(``(angle_increment, gate=..., range_min=..., range_max=..., **params)``; ``update``,
``feed``, ``run``), with the same bad-input behaviour as the core detector: REP 117
values, out-of-range samples and bad variances never raise and give ``gap`` /
``resume`` events; bad construction raises ``ValueError`` naming the parameter.

========================  ============  ==========  ===========================================
class                     name          on-line?    feature
========================  ============  ==========  ===========================================
RangeJumpDetector         range_jump    yes         ``|r(k+1) − r(k)|`` above a threshold
BreakpointDetector        breakpoint    yes         Borges & Aldon (2004) adaptive breakpoint
CurvatureDetector         curvature     no          LOAM (Zhang & Singh 2014) sharp points
SplitMergeDetector        split_merge   no          laser_line_extraction split-and-merge
========================  ============  ==========  ===========================================

Common conventions
------------------
* Sample ``k`` is at bearing ``k·γ`` (γ = ``angle_increment``); only relative bearings
  matter, so ``angle_min`` is not needed.  Points are ``X_k = r_k (cos kγ, sin kγ)``.
* Validity is the core's (REP 117, ``[range_min, range_max]``, variance finite and
  > 0).  Features only fall on valid samples; nothing is computed across an invalid
  sample except where a baseline's reference says so (split-and-merge, whose
  reference implementation drops invalid points and lets ``max_line_gap`` decide).
* ``gate`` is the threshold on each detector's own statistic ``D`` (documented per
  class; it is *not* the χ² gate of the gradient detector).  A feature's kind says
  what the test found (:data:`~gradedge.events.FEATURE_KINDS`): ``jump`` for
  ``range_jump`` and ``breakpoint`` (a break between two consecutive samples),
  ``corner`` for ``curvature`` (a sharp point: the near side of a jump is one too) and
  for the meeting point of two ``split_merge`` lines, ``line_end`` for its other line
  ends.
* Traces of :class:`~gradedge.events.DetectionResult`: the on-line baselines fill
  ``D``, ``lower``/``upper`` (the range interval on ray k+1 that would not be a
  feature), ``d_minus = d_plus`` (the range the test is centred on) and ``phase`` = 2
  where the test was applied; ``s_minus``/``s_plus`` are NaN (no innovation
  variance).  The whole-scan baselines have no per-sample gate: ``phase`` is 0
  everywhere, ``D`` holds the per-sample statistic where one exists (curvature) or
  the feature's ``D`` (split-and-merge corners), everything else is NaN.
* Whole-scan baselines (:class:`ScanDetector`; ``whole_scan = True``, the attribute
  the harness asks) buffer the stream: ``update`` and
  ``feed`` return the ``gap``/``resume`` events at once, as the core does, and
  :meth:`ScanDetector.end_scan` runs the detector over the buffered scan, returns its
  :class:`DetectionResult` and starts the next scan.  ``run`` is ``reset`` + ``feed``
  + ``end_scan``.  Their feature events describe a point, not a break between two
  samples: ``last_index = next_index = index``.

References
----------
* G. A. Borges and M.-J. Aldon, "Line extraction in 2D range images for mobile
  robotics", J. Intelligent and Robotic Systems 40(3), 267–297, 2004 (Sect. 3.1, the
  adaptive breakpoint detector).
* J. Zhang and S. Singh, "LOAM: Lidar Odometry and Mapping in Real-time", RSS 2014
  (Sect. V-A, Eq. 1), and its public ``scanRegistration`` code (loam_velodyne);
  T. Shan and B. Englot, "LeGO-LOAM", IROS 2018, for the range-difference occlusion
  test.
* M. Gallant, ``laser_line_extraction`` ROS package (github.com/kam3k/
  laser_line_extraction), and S. T. Pfister, S. I. Roumeliotis and J. W. Burdick,
  "Weighted line fitting algorithms for mobile robot map building and efficient data
  representation", ICRA 2003, for its line fit and covariance.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

from gradedge.stream import NO_GATE, TRACK, Detector, validate_config
from gradedge.events import FEATURE_KINDS, DetectionResult, Event

__all__ = [
    "RangeJumpDetector", "BreakpointDetector", "CurvatureDetector", "SplitMergeDetector",
    "ScanDetector", "Line", "curvature", "split_and_merge", "fit_line", "BASELINES",
]

_NAN = math.nan
_BIG = sys.float_info.max


def _number(name, value, *, low=None, high=None, low_open=True, high_open=True, finite=True):
    """``value`` as a float inside the given interval, else ``ValueError`` naming it."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    ok = not math.isnan(x) and (math.isfinite(x) or not finite)
    if ok and low is not None:
        ok = x > low if low_open else x >= low
    if ok and high is not None:
        ok = x < high if high_open else x <= high
    if not ok:
        lo = "" if low is None else f"{'(' if low_open else '['}{low:g}"
        hi = "" if high is None else f"{high:g}{')' if high_open else ']'}"
        where = f" in {lo or '(-inf'}, {hi or 'inf)'}" if (lo or hi) else ""
        raise ValueError(f"{name} must be a {'finite ' if finite else ''}number{where}, got {value!r}")
    return x


def _integer(name, value, low):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _finite_or_big(D):
    return D if D < _BIG else _BIG  # NaN never reaches here; inf saturates


# ---------------------------------------------------------------------------------------
# On-line baselines
# ---------------------------------------------------------------------------------------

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
        self.incidence_limit = _number("incidence_limit", incidence_limit, low=gamma, high=math.pi / 2,
                                       high_open=False)
        self.sigma_factor = _number("sigma_factor", sigma_factor, low=0.0, low_open=False)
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
        D = _finite_or_big(D)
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


# ---------------------------------------------------------------------------------------
# Whole-scan baselines
# ---------------------------------------------------------------------------------------

class ScanDetector(Detector):
    """A whole-scan detector behind the stream interface.

    ``update``/``feed`` buffer the samples and return the ``gap``/``resume`` events
    at once (validity is known on-line); the features need the whole scan and come
    from :meth:`end_scan`, which also starts the next scan.  Subclasses implement
    ``_detect(ranges, variances, valid) -> (features, D_trace)`` where ``features``
    is a list of ``(index, D or None)`` (of the kind ``kinds[0]``) or ``(index, D or
    None, kind)``, at most one per index.
    """

    name = "scan"
    whole_scan = True

    def reset(self) -> None:
        self._samples = []  # (k, r, σ_r²) of the valid samples of this scan
        self._events = []   # gap/resume events of this scan
        super().reset()

    def _reset_track(self):
        pass  # a gap ends nothing here; the buffer is the scan's

    def _track(self, k, z, var):
        self._samples.append((k, z, var))
        return None, NO_GATE

    def _step(self, z, var):
        event, trace = super()._step(z, var)
        if event is not None:
            self._events.append(event)
        return event, trace

    def end_scan(self) -> DetectionResult:
        """Detect features in the samples since the last ``reset``/``end_scan``.

        Indices count from the first sample of this scan.  The detector is then
        reset: the next sample is index 0 of the next scan.
        """
        n = self._k
        ranges = np.full(n, np.nan)
        variances = np.full(n, np.nan)
        valid = np.zeros(n, dtype=bool)
        if self._samples:
            k, z, var = (np.array(c) for c in zip(*self._samples))
            k = k.astype(np.int64)
            ranges[k], variances[k], valid[k] = z, var, True
        with np.errstate(all="ignore"):
            features, D_trace = self._detect(ranges, variances, valid)
        features = sorted((f if len(f) == 3 else (*f, self.kinds[0]) for f in features), key=lambda f: f[0])
        feature_events = [Event(int(i), kind, None if D is None else float(_finite_or_big(D)), self.gate,
                                float(ranges[i]), int(i), float(ranges[i]), int(i), float(ranges[i]))
                          for i, D, kind in features]
        # stream order; at one index a resume comes before the feature it starts
        events = sorted(self._events + feature_events, key=lambda e: (e.index, e.kind in FEATURE_KINDS))
        nan = np.full(n, np.nan)
        result = DetectionResult(np.array([f[0] for f in features], dtype=np.int64), events,
                                 np.asarray(D_trace, dtype=np.float64), nan.copy(), nan.copy(), nan.copy(),
                                 nan.copy(), nan.copy(), nan.copy(), phase=np.zeros(n, dtype=np.int8))
        self.reset()
        return result

    def run(self, ranges, variances) -> DetectionResult:
        """Detect features in one whole scan, from a fresh stream."""
        self.reset()
        self.feed(ranges, variances)  # validates the arrays like the core's run
        return self.end_scan()

    def _detect(self, ranges, variances, valid):  # pragma: no cover - abstract
        raise NotImplementedError


# -- LOAM curvature -----------------------------------------------------------------------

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
        self.neighbours = _integer("neighbours", neighbours, 1)
        self.sectors_per_turn = _integer("sectors_per_turn", sectors_per_turn, 1)
        self.max_sharp = _integer("max_sharp", max_sharp, 1)
        self.occlusion_gap = _number("occlusion_gap", occlusion_gap, low=0.0)
        self.max_incidence = _number("max_incidence", max_incidence, low=0.0, high=math.pi / 2)
        self.neighbour_gap = _number("neighbour_gap", neighbour_gap, low=0.0)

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


# -- split-and-merge (laser_line_extraction) ----------------------------------------------

@dataclass(frozen=True, eq=False)
class Line:
    """One extracted line segment.

    Attributes
    ----------
    indices : (m,) int
        Samples on the line, increasing.
    radius, angle : float
        Polar form ``x cos α + y sin α = ρ``, ρ ≥ 0 (m), α in (−π, π] (rad).
    covariance : (2, 2) float
        Covariance of (ρ, α) from the weighted fit (m², m·rad, rad²); ``inf``
        entries where the fit did not converge to finite values.
    start, end : (2,) float
        The first and last sample projected onto the line (m).
    """

    indices: np.ndarray
    radius: float
    angle: float
    covariance: np.ndarray
    start: np.ndarray
    end: np.ndarray

    @property
    def first(self) -> int:
        return int(self.indices[0])

    @property
    def last(self) -> int:
        return int(self.indices[-1])


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _project(p, rho, alpha):
    n = np.array([math.cos(alpha), math.sin(alpha)])
    return p - (p @ n - rho) * n


def fit_line(r, phi, var_r, var_phi, angle_tol=1e-4, radius_tol=1e-4, max_iter=100, covariance="fisher"):
    """Weighted line fit of Pfister et al. (2003), as laser_line_extraction uses it.

    Each point's distance to the line ``ρ − r cos(α − φ)`` has variance
    ``P_i = σ_r² cos²(α − φ_i) + σ_φ² r_i² sin²(α − φ_i)``; for fixed α the best
    ``ρ = Σ (r_i cos(α − φ_i) / P_i) / Σ 1/P_i``, and α takes Newton steps on
    ``J(α) = Σ (r_i cos(α − φ_i) − ρ)² / P_i`` until both change by less than the
    tolerances (the package's ``least_sq_*_thresh``).  We start from the
    total-least-squares line (the package starts from the endpoint chord: the same
    minimum) and stop after ``max_iter`` steps.

    Covariance of (ρ, α):

    * ``"fisher"`` (default): the inverse Fisher information of this weighted least
      squares, ``(Jᵀ W J)⁻¹`` with ``J_i = ∂d_i/∂(ρ, α) = (−1, −r_i sin(α − φ_i))``
      and ``W = diag(1/P_i)``.
    * ``"package"``: the package's formulas, ``P_ρρ = 1 / Σ 1/P_i``,
      ``P_ρα = P_ρρ A / G``, ``P_αα = B / G²`` with ``A = Σ 2 r_i sin(α − φ_i) / P_i``,
      ``B = Σ 4 r_i² sin²(α − φ_i) / P_i``, ``G = J''(α)``.  Its ``P_ρρ`` and ``P_αα``
      are those of each parameter with the other known: for a segment whose foot of
      perpendicular lies outside it (the usual case) they are several times too
      small, and the merge χ² keeps pieces of one noisy wall apart (a 1 cm-noise
      wall cut by noise into five pieces gave χ² of 19 to 2460; with "fisher", 0.8
      to 1.5).  ``tests/test_baselines.py`` checks "fisher" against the spread of
      repeated fits.

    r, phi, var_r : (m,) float (m, rad, m²); var_phi : float (rad²).
    Returns ``(radius, angle, covariance (2, 2))``; covariance entries are ``inf``
    when the fit is not finite.
    """
    x, y = r * np.cos(phi), r * np.sin(phi)
    mx, my = x.mean(), y.mean()
    sxx, syy, sxy = np.mean((x - mx) ** 2), np.mean((y - my) ** 2), np.mean((x - mx) * (y - my))
    alpha = 0.5 * math.atan2(-2.0 * sxy, syy - sxx)  # normal of the TLS line
    rho = mx * math.cos(alpha) + my * math.sin(alpha)
    bad = (rho, alpha, np.full((2, 2), np.inf))
    if not (math.isfinite(alpha) and math.isfinite(rho)):
        return bad
    k2 = r * r * var_phi - var_r
    for _ in range(max_iter):
        c, s = np.cos(alpha - phi), np.sin(alpha - phi)
        P = var_r * c * c + var_phi * r * r * s * s
        w = 1.0 / P
        p_rr = 1.0 / w.sum()
        rho_new = p_rr * np.sum(r * c * w)
        d = r * c - rho_new
        a, ap, app = d * d, -2.0 * r * s * d, 2.0 * r * r * s * s - 2.0 * r * c * d
        b, bp, bpp = P, 2.0 * k2 * c * s, 2.0 * k2 * (c * c - s * s)
        num = np.sum((ap * b - a * bp) / (b * b))
        G = np.sum(((app * b - a * bpp) * b - 2.0 * (ap * b - a * bp) * bp) / b ** 3)
        step = -num / G if G != 0.0 else 0.0
        if not (math.isfinite(rho_new) and math.isfinite(step)):
            return bad
        done = abs(rho_new - rho) <= radius_tol and abs(step) <= angle_tol
        rho, alpha = rho_new, alpha + step
        if done:
            break
    if rho < 0.0:
        rho, alpha = -rho, alpha + math.pi
    alpha = float(_wrap(alpha))
    c, s = np.cos(alpha - phi), np.sin(alpha - phi)
    P = var_r * c * c + var_phi * r * r * s * s
    w = 1.0 / P
    if covariance == "fisher":
        # (Jᵀ W J)⁻¹, J_i = (−1, −r_i s_i)
        t = r * s
        f_rr, f_ra, f_aa = w.sum(), np.sum(w * t), np.sum(w * t * t)
        det = f_rr * f_aa - f_ra * f_ra
        cov = np.array([[f_aa, -f_ra], [-f_ra, f_rr]]) / det
        ok = det > 0.0
    else:
        p_rr = 1.0 / w.sum()
        d = r * c - p_rr * np.sum(r * c * w)
        a, ap, app = d * d, -2.0 * r * s * d, 2.0 * r * r * s * s - 2.0 * r * c * d
        b, bp, bpp = P, 2.0 * k2 * c * s, 2.0 * k2 * (c * c - s * s)
        G = np.sum(((app * b - a * bpp) * b - 2.0 * (ap * b - a * bp) * bp) / b ** 3)
        A, B = np.sum(2.0 * r * s * w), np.sum(4.0 * r * r * s * s * w)
        cov = np.array([[p_rr, p_rr * A / G], [p_rr * A / G, B / G ** 2]])
        ok = G > 0.0
    if not (ok and np.all(np.isfinite(cov)) and math.isfinite(rho)):
        return float(rho), alpha, np.full((2, 2), np.inf)
    return float(rho), alpha, cov


def _chi2(l1, l2):
    """``dLᵀ (P₁ + P₂)⁻¹ dL`` of two lines' (ρ, α), angle difference wrapped; inf if singular."""
    dL = np.array([l1.radius - l2.radius, _wrap(l1.angle - l2.angle)])
    S = l1.covariance + l2.covariance
    det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
    if not (np.all(np.isfinite(S)) and det > 0.0):
        return math.inf
    q = (dL[0] * (S[1, 1] * dL[0] - S[0, 1] * dL[1]) + dL[1] * (S[0, 0] * dL[1] - S[1, 0] * dL[0])) / det
    return float(q) if math.isfinite(q) else math.inf


def _distance_to_chord(P, a, b):
    """Perpendicular distance of points P (m, 2) to the line through a and b; inf if not finite."""
    e = b - a
    length = math.hypot(e[0], e[1])
    if length > 0.0 and math.isfinite(length):
        d = np.abs(e[0] * (P[:, 1] - a[1]) - e[1] * (P[:, 0] - a[0])) / length
    else:
        d = np.hypot(P[:, 0] - a[0], P[:, 1] - a[1])
    return np.where(np.isfinite(d), d, np.inf)


class _RangeArgmax:
    """First index of the largest value in ``values[lo:hi + 1]`` in O(1) per query
    (a sparse table of block argmaxes; built in O(n log n)); as ``np.argmax`` on the
    slice, for values without NaN."""

    def __init__(self, values):
        self.values = v = values
        idx = np.arange(v.size)
        self.levels = [idx]
        width = 1
        while 2 * width <= v.size:
            left, right = idx[:-width], idx[width:]
            idx = np.where(v[right] > v[left], right, left)  # ties: the left block's, the first
            self.levels.append(idx)
            width *= 2

    def __call__(self, lo, hi):
        k = (hi - lo + 1).bit_length() - 1
        level = self.levels[k]
        i, j = int(level[lo]), int(level[hi - (1 << k) + 1])
        return j if self.values[j] > self.values[i] else i


#: Margin (relative, and absolute per metre of coordinates) by which a bound on the
#: distance to a chord must clear min_split_dist before the exact distances are
#: skipped: far above the rounding of the float distances (~1e-15 relative).
_BOUND_MARGIN = 1e-9


#: Runs of fewer points than this have their distances computed rather than bounded.
_HULL_MIN = 64


def _hull(x, y):
    """The vertices (vx, vy) of the convex hull of the points, or None (degenerate or
    not finite: no bound)."""
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        return None
    try:
        from scipy.spatial import ConvexHull, QhullError
    except ImportError:  # pragma: no cover - scipy is a dependency
        return None
    try:
        v = ConvexHull(np.column_stack([x, y])).vertices
    except (QhullError, ValueError):
        return None
    return x[v], y[v]


def _split_runs(pts, min_split_dist, max_line_gap):
    """Step 3 of :func:`split_and_merge`: the (lo, hi) runs of the recursive split of
    the points ``pts`` (m, 2), in scan order.

    The decisions are those of splitting each run with its interior distances to its
    endpoint chord and its gaps computed afresh (tests/baselines_reference.py); the
    search is faster in two exact ways:

    * the gaps between consecutive points are computed once, and the widest gap of a
      run comes from a range-argmax table (O(1) per run, the first of equal maxima
      as ``np.argmax``);
    * a run split across a gap (its interior within ``min_split_dist`` of its chord)
      gives two parts whose interior points are among its own.  The largest distance
      of those points to a part's chord is at most the largest over the convex hull
      of the run's interior (scipy's Qhull, computed once per run): where that bound,
      with a margin far above rounding, is below ``min_split_dist``, the part cannot
      be split by distance and its distances are not computed (only the gap then
      decides); the bound is handed down to the parts of the parts.  This removes the
      quadratic cost of runs peeled one sparse point at a time (a wall at grazing
      incidence, whose gaps widen towards its far end).  Every other run has its
      distances computed exactly as before (``_distance_to_chord``).
    """
    m = pts.shape[0]
    x, y = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
    gaps = np.hypot(np.diff(x), np.diff(y))
    gaps = np.where(np.isfinite(gaps), gaps, np.inf)
    widest = _RangeArgmax(gaps)
    runs = []
    # (lo, hi, hull): hull = None or (vx, vy), points whose convex hull holds every
    # interior point of this run
    stack = [(0, m - 1, None)]
    while stack:
        lo, hi, hull = stack.pop()
        if hi - lo < 1:
            continue
        exact = True
        if hi - lo >= 2 and hull is not None:
            ex, ey = x[hi] - x[lo], y[hi] - y[lo]
            length = math.hypot(ex, ey)
            if length > 0.0 and math.isfinite(length):
                vx, vy = hull
                bound = float(np.max(np.abs(ex * (vy - y[lo]) - ey * (vx - x[lo])))) / length
                scale = abs(x[lo]) + abs(y[lo]) + length
                if bound + _BOUND_MARGIN * (bound + scale) < min_split_dist:
                    exact = False  # cannot split by distance
        if exact:
            if hi - lo >= 2:
                seg = pts[lo:hi + 1]
                dist = _distance_to_chord(seg[1:-1], seg[0], seg[-1])
                i_max = int(np.argmax(dist)) + 1
                dist_max = dist[i_max - 1]
            else:
                i_max, dist_max = 0, 0.0
            if dist_max >= min_split_dist:
                stack.append((lo + i_max, hi, None))
                stack.append((lo, lo + i_max - 1, None))
                continue
        i_gap = widest(lo, hi - 1) - lo
        if not gaps[lo + i_gap] >= max_line_gap:
            runs.append((lo, hi))
            continue
        if exact:
            hull = _hull(x[lo + 1:hi], y[lo + 1:hi]) if hi - lo > _HULL_MIN else None
        stack.append((lo + i_gap + 1, hi, hull))
        stack.append((lo, lo + i_gap, hull))
    return runs


def split_and_merge(ranges, variances, angle_increment, valid, *, min_line_points=9, min_line_length=0.5,
                    min_split_dist=0.05, outlier_dist=0.05, max_line_gap=0.4, merge_chi2=3.0,
                    bearing_std_dev=1e-3, range_std_dev=None, least_sq_angle_thresh=1e-4,
                    least_sq_radius_thresh=1e-4, covariance="fisher") -> list[Line]:
    """Line segments of one scan by laser_line_extraction's algorithm.

    1. Candidates: the valid samples (the package's ``min_range``/``max_range``
       filter is the detector's ``range_min``/``range_max``).
    2. Outliers: a sample whose range differs by more than ``outlier_dist`` from both
       neighbouring candidates (at the ends, the next two) and that lies more than
       ``min_split_dist`` from the chord through them is dropped.
    3. Split, recursively: a run whose interior point farthest from its endpoint
       chord is ≥ ``min_split_dist`` away is split there (that point starts the
       second part); else a run whose widest gap between consecutive points is
       ≥ ``max_line_gap`` is split across that gap; else it is a line.
    4. Lines with fewer than ``min_line_points`` samples or shorter than
       ``min_line_length`` (chord) are dropped.
    5. Each line gets the weighted fit of :func:`fit_line`, with each sample's own
       variance (or ``range_std_dev²`` if given, as the package does), and the
       ``covariance`` of :func:`fit_line` (default "fisher"; "package" for the
       package's formulas).
    6. Merge, in one pass over consecutive lines: if ``χ² = dLᵀ (P₁ + P₂)⁻¹ dL <
       merge_chi2`` for L = (ρ, α), the two become one line with
       ``P = (P₁⁻¹ + P₂⁻¹)⁻¹``, ``L = P (P₁⁻¹ L₁ + P₂⁻¹ L₂)``, which is then compared
       with the next.

    Departures from the package's code, all bug fixes: its split drops the point
    before the split and the last point of each run (half-open copies), and splits
    one point off the wrong side of an interior gap; its merge doubles the index
    list with zeros and does not wrap the angle difference (collinear lines at
    α ≈ ±π never merge); its least-squares loop has no iteration limit.

    ranges, variances : (n,) float (m, m²); valid : (n,) bool.  Returns lines in
    scan order.
    """
    gamma = float(angle_increment)
    cand = np.flatnonzero(valid)
    r_all = np.asarray(ranges, dtype=np.float64)
    phi_all = np.arange(r_all.size) * gamma
    pts_all = np.column_stack([r_all * np.cos(phi_all), r_all * np.sin(phi_all)])
    # 2. outlier filter
    m = cand.size
    if m >= 3:
        j = np.concatenate([[1], np.arange(m - 2), [m - 2]])
        k = np.concatenate([[2], np.arange(2, m), [m - 3]])
        ri, rj, rk = r_all[cand], r_all[cand[j]], r_all[cand[k]]
        far = (np.abs(ri - rj) > outlier_dist) & (np.abs(ri - rk) > outlier_dist)
        keep = np.ones(m, dtype=bool)
        for t in np.flatnonzero(far):
            d = _distance_to_chord(pts_all[cand[t]][None, :], pts_all[cand[j[t]]], pts_all[cand[k[t]]])[0]
            keep[t] = not d > min_split_dist
        cand = cand[keep]
    if cand.size <= max(min_line_points, 3):
        return []
    pts = pts_all[cand]
    # 3. split, depth-first so that lines come out in scan order
    runs = _split_runs(pts, min_split_dist, max_line_gap)
    # 4. short and sparse lines
    var_phi = float(bearing_std_dev) ** 2
    lines = []
    for lo, hi in runs:
        chord = pts[hi] - pts[lo]
        if hi - lo + 1 < min_line_points or not math.hypot(chord[0], chord[1]) >= min_line_length:
            continue
        idx = cand[lo:hi + 1]
        var_r = (np.asarray(variances, dtype=np.float64)[idx] if range_std_dev is None
                 else np.full(idx.size, float(range_std_dev) ** 2))
        # 5. weighted fit
        rho, alpha, cov = fit_line(r_all[idx], phi_all[idx], var_r, var_phi,
                                   least_sq_angle_thresh, least_sq_radius_thresh, covariance=covariance)
        lines.append(_make_line(idx, rho, alpha, cov, pts_all))
    # 6. merge consecutive lines.  A merged line's indices are joined once, when it is
    # final (joining at every merge is quadratic in a chain of merges); only its first
    # and last index are used before that.
    merged, parts = [], []
    for line in lines:
        own = line.indices
        if merged and _chi2(merged[-1], line) < merge_chi2:
            prev = merged.pop()
            try:
                I1, I2 = np.linalg.inv(prev.covariance), np.linalg.inv(line.covariance)
                Pm = np.linalg.inv(I1 + I2)
            except np.linalg.LinAlgError:
                Pm = np.full((2, 2), np.nan)
            L1 = np.array([prev.radius, prev.angle])
            L2 = np.array([line.radius, prev.angle + _wrap(line.angle - prev.angle)])
            Lm = Pm @ (I1 @ L1 + I2 @ L2) if np.all(np.isfinite(Pm)) else Pm[0]
            if np.all(np.isfinite(Lm)) and np.all(np.isfinite(Pm)):
                rho, alpha = float(Lm[0]), float(Lm[1])
                if rho < 0.0:
                    rho, alpha = -rho, alpha + math.pi
                ends = np.array([prev.indices[0], line.indices[-1]])
                line = _make_line(ends, rho, float(_wrap(alpha)), Pm, pts_all)
                parts[-1].append(own)
            else:  # numerically hopeless: keep both
                merged.append(prev)
                parts.append([own])
        else:
            parts.append([own])
        merged.append(line)
    return [line if len(p) == 1 else Line(np.concatenate(p), line.radius, line.angle, line.covariance, line.start,
                                          line.end)
            for line, p in zip(merged, parts)]


def _make_line(idx, rho, alpha, cov, pts_all):
    return Line(idx, rho, alpha, cov, _project(pts_all[idx[0]], rho, alpha), _project(pts_all[idx[-1]], rho, alpha))


class SplitMergeDetector(ScanDetector):
    """Split-and-merge line extraction (laser_line_extraction), features at line ends.

    Lines come from :func:`split_and_merge`.  The features are:

    * a ``corner`` where two consecutive lines meet: their facing ends are within
      ``max_line_gap`` of each other and the intersection of the two fitted lines is
      within ``max_line_gap`` of both.  The feature is the sample between the two
      ends whose bearing is nearest the intersection; its ``D`` is the two lines'
      χ² (≥ ``gate`` since they were not merged).
    * a ``line_end`` at every other line end (first or last sample of a line), ``D``
      None: jump edges, ends at gaps, ends at unmodelled clutter.

    ``gate`` is the merge threshold on χ², default 3 (the package's hard-coded 3).
    The other defaults are the package's ROS parameter defaults
    (``line_extraction_ros.cpp`` ``loadParameters`` and its README):
    ``min_line_points`` 9, ``min_line_length`` 0.5 m, ``min_split_dist`` 0.05 m,
    ``outlier_dist`` 0.05 m, ``max_line_gap`` 0.4 m, ``bearing_std_dev`` 1e-3 rad,
    ``least_sq_angle_thresh`` 1e-4 rad, ``least_sq_radius_thresh`` 1e-4 m;
    ``range_std_dev`` (package: 0.02 m) is None by default, meaning each sample's
    own variance; ``min_range`` 0.4 m and ``max_range`` 10 000 m are this detector's
    ``range_min``/``range_max``, left at the sensor's limits.  ``covariance``
    "fisher" (default) or "package" chooses the line covariance that the merge χ²
    uses (see :func:`fit_line`: the package's understates it).

    The lines of the last scan are kept in :attr:`lines`.
    """

    name = "split_merge"
    kinds = ("corner", "line_end")

    def __init__(self, angle_increment, gate=3.0, range_min=0.0, range_max=math.inf, min_line_points=9,
                 min_line_length=0.5, min_split_dist=0.05, outlier_dist=0.05, max_line_gap=0.4,
                 bearing_std_dev=1e-3, range_std_dev=None, least_sq_angle_thresh=1e-4,
                 least_sq_radius_thresh=1e-4, covariance="fisher"):
        super().__init__(angle_increment, gate, range_min, range_max)
        if covariance not in ("fisher", "package"):
            raise ValueError(f"covariance must be 'fisher' or 'package', got {covariance!r}")
        self.params = {
            "min_line_points": _integer("min_line_points", min_line_points, 2),
            "min_line_length": _number("min_line_length", min_line_length, low=0.0, low_open=False),
            "min_split_dist": _number("min_split_dist", min_split_dist, low=0.0),
            "outlier_dist": _number("outlier_dist", outlier_dist, low=0.0, low_open=False),
            "max_line_gap": _number("max_line_gap", max_line_gap, low=0.0),
            "bearing_std_dev": _number("bearing_std_dev", bearing_std_dev, low=0.0),
            "range_std_dev": None if range_std_dev is None else _number("range_std_dev", range_std_dev, low=0.0),
            "least_sq_angle_thresh": _number("least_sq_angle_thresh", least_sq_angle_thresh, low=0.0),
            "least_sq_radius_thresh": _number("least_sq_radius_thresh", least_sq_radius_thresh, low=0.0),
            "covariance": covariance,
        }
        self.lines: list[Line] = []

    def config(self) -> dict:
        return {**super().config(), **self.params}

    def _detect(self, ranges, variances, valid):
        gamma = self.angle_increment
        self.lines = lines = split_and_merge(ranges, variances, gamma, valid, merge_chi2=self.gate, **self.params)
        D = np.full(ranges.size, np.nan)
        ends = {}
        for line in lines:
            ends[line.first] = None
            ends[line.last] = None
        gap = self.params["max_line_gap"]
        corners = set()
        for a, b in zip(lines[:-1], lines[1:]):
            p = _corner(a, b)
            if p is None or not (np.hypot(*(a.end - b.start)) <= gap and np.hypot(*(p - a.end)) <= gap
                                 and np.hypot(*(p - b.start)) <= gap):
                continue
            # the valid sample between the two ends whose bearing is nearest the corner
            bearing = a.last * gamma + _wrap(math.atan2(p[1], p[0]) - a.last * gamma)
            between = np.flatnonzero(valid[a.last:b.first + 1]) + a.last
            k = int(between[np.argmin(np.abs(between * gamma - bearing))])
            chi2 = _chi2(a, b)
            ends.pop(a.last, None)
            ends.pop(b.first, None)
            ends[k] = chi2 if math.isfinite(chi2) else None
            corners.add(k)
            if ends[k] is not None:
                D[k] = ends[k]
        return [(k, d, "corner" if k in corners else "line_end") for k, d in sorted(ends.items())], D


def _corner(a: Line, b: Line):
    """Intersection of two lines in polar form, or None if (nearly) parallel."""
    det = math.sin(b.angle - a.angle)
    if abs(det) < 1e-9:
        return None
    x = (a.radius * math.sin(b.angle) - b.radius * math.sin(a.angle)) / det
    y = (b.radius * math.cos(a.angle) - a.radius * math.cos(b.angle)) / det
    p = np.array([x, y])
    return p if np.all(np.isfinite(p)) else None


#: Baseline classes by registry name, to merge into :data:`gradedge.DETECTORS`.
BASELINES: dict[str, type[Detector]] = {
    cls.name: cls for cls in (RangeJumpDetector, BreakpointDetector, CurvatureDetector, SplitMergeDetector)
}
