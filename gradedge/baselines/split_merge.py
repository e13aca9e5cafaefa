"""Split-and-merge line extraction (laser_line_extraction): the line-end baseline
(whole-scan), with its weighted line fit.

References: M. Gallant, ``laser_line_extraction`` ROS package (github.com/kam3k/
laser_line_extraction), and S. T. Pfister, S. I. Roumeliotis and J. W. Burdick,
"Weighted line fitting algorithms for mobile robot map building and efficient data
representation", ICRA 2003, for its line fit and covariance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gradedge.baselines.common import ScanDetector, check_integer, check_number

__all__ = ["Line", "fit_line", "split_and_merge", "SplitMergeDetector"]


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
      to 1.5).  ``tests/unit/gradedge/test_baselines.py`` checks "fisher" against the spread of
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
    endpoint chord and its gaps computed afresh (pinned by its results: tests/fixtures/baselines.json.gz); the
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
            "min_line_points": check_integer("min_line_points", min_line_points, 2),
            "min_line_length": check_number("min_line_length", min_line_length, low=0.0, low_open=False),
            "min_split_dist": check_number("min_split_dist", min_split_dist, low=0.0),
            "outlier_dist": check_number("outlier_dist", outlier_dist, low=0.0, low_open=False),
            "max_line_gap": check_number("max_line_gap", max_line_gap, low=0.0),
            "bearing_std_dev": check_number("bearing_std_dev", bearing_std_dev, low=0.0),
            "range_std_dev": None if range_std_dev is None else check_number("range_std_dev", range_std_dev, low=0.0),
            "least_sq_angle_thresh": check_number("least_sq_angle_thresh", least_sq_angle_thresh, low=0.0),
            "least_sq_radius_thresh": check_number("least_sq_radius_thresh", least_sq_radius_thresh, low=0.0),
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
