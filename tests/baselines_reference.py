"""Test-only reference: ``split_and_merge`` of ``gradedge.baselines`` as it was before
the split search was made linear in practice (issue 11), kept verbatim (with its
``_distance_to_chord`` and ``_make_line``) as the reference that the fast version is
checked against (tests/test_baselines_fast.py): identical lines, hence identical
events.  ``fit_line``, ``_chi2``, ``_wrap``, ``_project`` and ``Line`` are imported
from gradedge.baselines (unchanged by that work)."""

from __future__ import annotations

import math

import numpy as np

from gradedge.baselines.split_merge import Line, _chi2, _project, _wrap, fit_line

__all__ = ["reference_split_and_merge"]

_ = Line  # the type of the returned lines


def _distance_to_chord(P, a, b):
    """Perpendicular distance of points P (m, 2) to the line through a and b; inf if not finite."""
    e = b - a
    length = math.hypot(e[0], e[1])
    if length > 0.0 and math.isfinite(length):
        d = np.abs(e[0] * (P[:, 1] - a[1]) - e[1] * (P[:, 0] - a[0])) / length
    else:
        d = np.hypot(P[:, 0] - a[0], P[:, 1] - a[1])
    return np.where(np.isfinite(d), d, np.inf)


def reference_split_and_merge(ranges, variances, angle_increment, valid, *, min_line_points=9, min_line_length=0.5,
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
    runs, stack = [], [(0, cand.size - 1)]
    while stack:
        lo, hi = stack.pop()
        if hi - lo < 1:
            continue
        seg = pts[lo:hi + 1]
        dist = _distance_to_chord(seg[1:-1], seg[0], seg[-1])
        gaps = np.hypot(np.diff(seg[:, 0]), np.diff(seg[:, 1]))
        gaps = np.where(np.isfinite(gaps), gaps, np.inf)
        i_max = int(np.argmax(dist)) + 1 if dist.size else 0
        dist_max = dist[i_max - 1] if dist.size else 0.0
        i_gap = int(np.argmax(gaps))
        if dist_max >= min_split_dist:
            first, second = (lo, lo + i_max - 1), (lo + i_max, hi)
        elif gaps[i_gap] >= max_line_gap:
            first, second = (lo, lo + i_gap), (lo + i_gap + 1, hi)
        else:
            runs.append((lo, hi))
            continue
        stack.append(second)
        stack.append(first)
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
    # 6. merge consecutive lines
    merged = []
    for line in lines:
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
                line = _make_line(np.concatenate([prev.indices, line.indices]), rho, float(_wrap(alpha)), Pm,
                                  pts_all)
            else:  # numerically hopeless: keep both
                merged.append(prev)
        merged.append(line)
    return merged


def _make_line(idx, rho, alpha, cov, pts_all):
    return Line(idx, rho, alpha, cov, _project(pts_all[idx[0]], rho, alpha), _project(pts_all[idx[-1]], rho, alpha))
