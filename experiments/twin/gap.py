"""The sim-to-real gap on the held-out half, and the real-vs-real floor it reads against.

All arrays are (N, n): scan k, beam i of the test half; ranges in m, +inf no return.

* **Returns.**  ``hit_agreement`` = P(sim and real agree on return / no return);
  ``balanced_hit_accuracy`` = the mean of the recall on real returns and the recall on
  real no-returns (a twin that never drops a beam scores 0.5, however often the sensor
  returns); ``dropout_auc`` = the area under the ROC curve of the dropout model's
  probability against the real no-returns (Mann–Whitney, ties counted half).
* **Ranges** on beams that return in both: |r_sim − r_real|, median and 90th
  percentile, broken down by range, incidence and distance to the nearest jump of the
  real scan.  *Dynamic* beams — real shorter than the map by more than
  :data:`DYNAMIC_M` in a run of at least :data:`DYNAMIC_RUN` beams (a person, a moved
  chair, a door) — are counted and reported apart, with the share of them that come
  from places the build half's beams mostly passed through (absent at other times, not
  a wall the map missed); the headline includes them, and ``static`` repeats it
  without them.
* **Floor.**  Each test scan with a build scan within :data:`FLOOR_POSITION_M` and
  :data:`FLOOR_HEADING_DEG` of its pose (the robot standing still, or passing again):
  the same numbers between the two real scans, beam by beam, and the twin's on those
  same test scans.  Few logs stand still often, so the floor is also taken against the
  nearest build scan within :data:`RENDER_POSITION_M` and :data:`RENDER_HEADING_DEG`
  *re-rendered* from the test scan's pose (its returns moved into the test laser's
  frame, the nearest per beam kept; a beam none lands on within half an increment is
  left out): what the sensor repeats across a small move, poses' errors included, as
  the twin's are (and again without the dynamic beams, ``static``: a build scan a
  moment apart sees the same person).  For the detectors' match rates the same scans are rendered as the
  surface they trace (:func:`render_surface`: a beam between two returns reads the
  segment between them), so the render is as smooth as the scan was
  (:func:`gradedge.experiments.twin.detectors.feature_floor`).
* **Planes.**  The residuals r − r_map on plane beams, sim against real: their
  two-sample Kolmogorov–Smirnov statistic.
"""

from __future__ import annotations

import numpy as np

from gradedge.experiments.twin.fit import EDGE_BINS, INCIDENCE_BINS_DEG, RANGE_BINS

__all__ = ["auc", "return_gap", "range_gap", "dynamic_beams", "floor_pairs", "floor_gap", "render", "render_surface", "rendered_pairs",
           "rendered_rule", "rendered_floor", "plane_ks",
           "DYNAMIC_M", "DYNAMIC_RUN", "FLOOR_POSITION_M", "FLOOR_HEADING_DEG"]

DYNAMIC_M = 0.3
DYNAMIC_RUN = 3
FLOOR_POSITION_M = 0.02
FLOOR_HEADING_DEG = 0.5
#: The re-rendered floor: a build scan within this distance (m) and heading (deg) of a test scan.
RENDER_POSITION_M = 0.3
RENDER_HEADING_DEG = 10.0


def auc(score: np.ndarray, positive: np.ndarray) -> float | None:
    """Area under the ROC curve of ``score`` for ``positive`` ((m,) each); None without both classes."""
    from scipy.stats import rankdata

    score, positive = np.asarray(score, dtype=np.float64).ravel(), np.asarray(positive, dtype=bool).ravel()
    n1, n0 = int(positive.sum()), int((~positive).sum())
    if n1 == 0 or n0 == 0:
        return None
    ranks = rankdata(score)
    return float((ranks[positive].sum() - n1 * (n1 + 1) / 2.0) / (n1 * n0))


def _stats(d: np.ndarray) -> dict:
    d = np.abs(d[np.isfinite(d)])
    if d.size == 0:
        return {"beams": 0, "median_m": None, "p90_m": None}
    return {"beams": int(d.size), "median_m": float(np.median(d)), "p90_m": float(np.percentile(d, 90))}


def return_gap(real: np.ndarray, sim: np.ndarray, valid: np.ndarray | None = None) -> dict:
    """Return / no-return agreement of ``sim`` with ``real`` on the ``valid`` beams (default all)."""
    v = np.ones(real.shape, dtype=bool) if valid is None else valid
    hr, hs = np.isfinite(real)[v], np.isfinite(sim)[v]
    rec_ret = float(np.mean(hs[hr])) if hr.any() else None
    rec_none = float(np.mean(~hs[~hr])) if (~hr).any() else None
    # the mean of both recalls, or none: with no real no-return (or no return) one recall
    # is undefined, and the other alone is no balanced accuracy
    return {"beams": int(hr.size), "hit_agreement": float(np.mean(hr == hs)),
            "balanced_hit_accuracy": None if rec_ret is None or rec_none is None else 0.5 * (rec_ret + rec_none),
            "recall_returns": rec_ret, "recall_no_returns": rec_none,
            "no_return_rate_real": float(np.mean(~hr)), "no_return_rate_sim": float(np.mean(~hs))}


def gaps_per_scan(ranges: np.ndarray) -> float:
    """Mean number of runs of no-return beams per scan.  An erroneous reading (NaN) is
    neither: it is passed over, so it neither starts a run nor splits one."""
    runs = []
    for row in ranges:
        miss = ~np.isfinite(row[~np.isnan(row)])
        runs.append(int(np.count_nonzero(miss & ~np.concatenate([[False], miss[:-1]]))))
    return float(np.mean(runs)) if runs else 0.0


def dynamic_beams(real: np.ndarray, map_ranges: np.ndarray) -> np.ndarray:
    """(N, n) bool: beams in a run of >= DYNAMIC_RUN where the real return is DYNAMIC_M
    or more in front of the map's (module docstring)."""
    with np.errstate(invalid="ignore"):
        short = np.isfinite(real) & (real < map_ranges - DYNAMIC_M)
    out = np.zeros_like(short)
    for k in range(short.shape[0]):
        s = np.concatenate([[False], short[k], [False]]).astype(np.int8)
        d = np.diff(s)
        for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
            if b - a >= DYNAMIC_RUN:
                out[k, a:b] = True
    return out


def _breakdown(d: np.ndarray, key: np.ndarray, edges, unit: str) -> list:
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (key >= lo) & (key < hi)
        out.append({f"{unit}": [lo, hi if hi < 10**6 else None], **_stats(d[m])})
    return out


def range_gap(real: np.ndarray, sim: np.ndarray, map_ranges: np.ndarray, incidence: np.ndarray,
              edge_real: np.ndarray, dynamic: np.ndarray) -> dict:
    """|r_sim − r_real| on the beams that return in both, with its breakdowns (module docstring)."""
    both = np.isfinite(real) & np.isfinite(sim)
    d = np.where(both, sim - np.where(both, real, 0.0), np.nan)
    big = both & (np.abs(np.nan_to_num(d)) > DYNAMIC_M)
    near = big & (edge_real <= 2)
    static = both & ~dynamic
    return {"range_residual_median_m": _stats(d[both])["median_m"], "range_residual_p90_m": _stats(d[both])["p90_m"],
            "beams_both": int(both.sum()),
            "static": _stats(d[static]),
            "misses_over_0.3m": {"beams": int(big.sum()), "within_2_beams_of_a_jump": int(near.sum()),
                                 "dynamic": int((big & dynamic).sum())},
            "by_range": _breakdown(d[both], real[both], RANGE_BINS, "range_m"),
            "by_incidence": _breakdown(d[both], np.degrees(np.nan_to_num(incidence[both], nan=89.9)),
                                       INCIDENCE_BINS_DEG, "incidence_deg"),
            "by_edge": _breakdown(d[both], edge_real[both], EDGE_BINS, "beams_to_jump")}


def dynamic_report(real: np.ndarray, sim: np.ndarray, dynamic: np.ndarray, seen_through: np.ndarray | None = None) -> dict:
    """The dynamic beams (:func:`dynamic_beams`): how many, in how many bursts, their residual;
    with ``seen_through`` ((N, n) bool, :meth:`~gradedge.experiments.twin.map.WallMap.seen_through`
    of each real return), the share of dynamic returns and of the other returns whose place
    the build half's beams mostly passed through: whether what the rule calls dynamic is
    really absent at other times, or a part of the world the map missed."""
    both = np.isfinite(real) & np.isfinite(sim)
    runs = int(sum(np.sum(np.diff(np.concatenate([[0], row.astype(np.int8), [0]])) == 1) for row in dynamic))
    d = np.where(both & dynamic, sim - np.where(both, real, 0.0), np.nan)
    out = {"rule": f"real return >= {DYNAMIC_M} m in front of the map in a run of >= {DYNAMIC_RUN} beams",
           "beams": int(dynamic.sum()), "share_of_returns": float(dynamic.sum() / max(1, np.isfinite(real).sum())),
           "bursts": runs, "scans_with_any": int(dynamic.any(axis=1).sum()),
           "residual": _stats(d[np.isfinite(d)])}
    if seen_through is not None:
        ret = np.isfinite(real) & (real > 0)
        dyn, other = ret & dynamic, ret & ~dynamic
        out["seen_through_by_the_build_half"] = {
            "rule": "a return whose 3 x 3 map cells the build half's beams passed through more often than they "
                    "returned from (hits < 0.3 of hits and passes): a place empty at most other times",
            "dynamic_returns": float(seen_through[dyn].mean()) if dyn.any() else None,
            "other_returns": float(seen_through[other].mean()) if other.any() else None}
    return out


def floor_pairs(test_poses: np.ndarray, build_poses: np.ndarray) -> list:
    """[(test row, build row, distance m, heading difference deg)]: each test scan's nearest
    build scan within FLOOR_POSITION_M and FLOOR_HEADING_DEG (module docstring)."""
    from scipy.spatial import cKDTree

    if not len(build_poses):
        return []
    tree = cKDTree(build_poses[:, :2])
    out = []
    for i, cand in enumerate(tree.query_ball_point(test_poses[:, :2], FLOOR_POSITION_M)):
        best = None
        for j in cand:
            dh = abs((test_poses[i, 2] - build_poses[j, 2] + np.pi) % (2 * np.pi) - np.pi)
            dist = float(np.hypot(*(test_poses[i, :2] - build_poses[j, :2])))
            if np.degrees(dh) <= FLOOR_HEADING_DEG and (best is None or dist < best[2]):
                best = (i, int(j), dist, float(np.degrees(dh)))
        if best is not None:
            out.append(best)
    return out


def floor_gap(pairs: list, test_real: np.ndarray, build_real: np.ndarray, test_sim: np.ndarray) -> dict:
    """The real-vs-real floor on ``pairs`` (:func:`floor_pairs`) beside the twin's gap on the same test scans."""
    rule = (f"test scans with a build scan within {FLOOR_POSITION_M} m and {FLOOR_HEADING_DEG} deg of their pose; "
            "beam by beam")
    if not pairs:
        return {"pairs": 0, "rule": rule, "note": "the log has no such pair: no floor"}
    ti = np.array([p[0] for p in pairs])
    bj = np.array([p[1] for p in pairs])
    a, b, s = test_real[ti], build_real[bj], test_sim[ti]

    def summary(x, y):
        both = np.isfinite(x) & np.isfinite(y)
        d = np.where(both, x - np.where(both, y, 0.0), np.nan)
        st = _stats(d[both])
        ret = return_gap(x, y)
        return {"range_residual_median_m": st["median_m"], "range_residual_p90_m": st["p90_m"], "beams_both": st["beams"],
                "hit_agreement": ret["hit_agreement"], "balanced_hit_accuracy": ret["balanced_hit_accuracy"]}

    return {"pairs": len(pairs), "rule": rule,
            "pose_distance_m_median": float(np.median([p[2] for p in pairs])),
            "heading_difference_deg_median": float(np.median([p[3] for p in pairs])),
            "real_vs_real": summary(a, b), "twin_on_same_scans": summary(a, s)}


def render(points: np.ndarray, origin: np.ndarray, heading: float, angle_min: float, increment: float,
           n: int) -> np.ndarray:
    """(n,) ranges of world ``points`` ((m, 2), finite) seen from a laser at ``origin`` with
    ``heading``: per beam the nearest point within half an increment of its bearing; NaN
    where none lands."""
    d = points - origin
    b = np.arctan2(d[:, 1], d[:, 0]) - heading - angle_min
    b = (b + np.pi) % (2 * np.pi) - np.pi if angle_min > -np.pi else b
    idx = np.round(b / increment).astype(np.int64)
    ok = (idx >= 0) & (idx < n) & (np.abs(b - idx * increment) <= 0.5 * increment)
    out = np.full(n, np.inf)
    np.minimum.at(out, idx[ok], np.hypot(d[ok, 0], d[ok, 1]))
    out[~np.isfinite(out)] = np.nan
    return out


#: The surface render (:func:`render_surface`): consecutive returns of a scan are one surface
#: when they lie within this distance (m), or within SURFACE_BEAMS beam spacings at their range.
SURFACE_GAP_M = 0.2
SURFACE_BEAMS = 4.0


def render_surface(ranges: np.ndarray, origin_b: np.ndarray, heading_b: float, origin: np.ndarray, heading: float,
                   angle_min: float, increment: float) -> np.ndarray:
    """(n,) ranges of a laser at ``origin`` / ``heading`` cast against the surface another
    scan of the same beams saw: ``ranges`` ((n,), +inf none) of a laser at ``origin_b`` /
    ``heading_b``, consecutive returns joined by a segment where they lie within
    SURFACE_GAP_M of each other (or SURFACE_BEAMS spacings at their range: a wall seen
    obliquely); each beam's nearest hit, NaN where it meets no segment.  Unlike
    :func:`render`, a beam between two returns reads the surface between them, not the
    nearest return's range: the render is as smooth as the surface was, which is what a
    detector of range discontinuities reads."""
    n = ranges.size
    a = heading_b + angle_min + increment * np.arange(n)
    ok = np.isfinite(ranges) & (ranges > 0)
    r = np.where(ok, ranges, 0.0)  # a beam without a return joins no segment (masked by ok below)
    p = np.stack([origin_b[0] + r * np.cos(a), origin_b[1] + r * np.sin(a)], axis=1)
    gap_ok = np.hypot(*(p[1:] - p[:-1]).T) <= np.maximum(SURFACE_GAP_M, SURFACE_BEAMS * increment * np.minimum(r[1:], r[:-1]))
    seg = np.flatnonzero(ok[1:] & ok[:-1] & gap_ok)
    out = np.full(n, np.nan)
    if not seg.size:
        return out
    A, E = p[seg] - origin, p[seg + 1] - p[seg]  # (m, 2): segment starts relative to the laser, and directions
    b = heading + angle_min + increment * np.arange(n)
    u = np.stack([np.cos(b), np.sin(b)], axis=1)  # (n, 2) beam directions
    den = u[:, None, 0] * E[None, :, 1] - u[:, None, 1] * E[None, :, 0]  # cross(u, E): (n, m)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (A[None, :, 0] * E[None, :, 1] - A[None, :, 1] * E[None, :, 0]) / den  # along the beam
        s = (A[None, :, 0] * u[:, None, 1] - A[None, :, 1] * u[:, None, 0]) / den  # along the segment
    # a beam through a joint of two segments meets both at s = 1 and s = 0, to rounding: a
    # little slack keeps it from slipping between them
    hit = (den != 0) & (t > 0) & (s >= -1e-9) & (s <= 1 + 1e-9)
    t = np.where(hit, t, np.inf).min(axis=1)
    out[np.isfinite(t)] = t[np.isfinite(t)]
    return out


def rendered_pairs(test, build) -> list:
    """[(test row, build row, distance m, points render (n,), surface render (n,))]: each test
    scan with a build scan within RENDER_POSITION_M and RENDER_HEADING_DEG of its pose, and
    the nearest such scan re-rendered from the test laser's pose — its returns (:func:`render`)
    and the surface they trace (:func:`render_surface`), NaN on a beam none lands on: the
    real scan the sensor gives across a small move, poses' errors included."""
    from scipy.spatial import cKDTree

    tree = cKDTree(build.origins)
    pts = build.points()
    out = []
    for i in range(len(test)):
        best = None
        for j in tree.query_ball_point(test.origins[i], RENDER_POSITION_M):
            dh = abs((test.headings[i] - build.headings[j] + np.pi) % (2 * np.pi) - np.pi)
            dd = float(np.hypot(*(test.origins[i] - build.origins[j])))
            if np.degrees(dh) <= RENDER_HEADING_DEG and (best is None or dd < best[1]):
                best = (j, dd)
        if best is None:
            continue
        j = best[0]
        ok = np.isfinite(build.ranges[j]) & (build.ranges[j] > 0)
        rr = render(pts[j, ok], test.origins[i], test.headings[i], test.angle_min, test.angle_increment, test.n_beams)
        rs = render_surface(build.ranges[j], build.origins[j], build.headings[j], test.origins[i], test.headings[i],
                            test.angle_min, test.angle_increment)
        out.append((i, int(j), best[1], rr, rs))
    return out


def rendered_rule() -> str:
    """How :func:`rendered_pairs` pairs the scans, in words (written beside its numbers)."""
    return (f"each test scan against the nearest build scan within {RENDER_POSITION_M} m and {RENDER_HEADING_DEG} "
            f"deg, its returns re-rendered from the test laser's pose")


def rendered_floor(test, build, test_sim: np.ndarray, pairs: list | None = None,
                   dynamic: np.ndarray | None = None) -> dict:
    """The re-rendered floor (module docstring): |r_build→test − r_real| against |r_sim − r_real|
    on the same beams; ``pairs``: :func:`rendered_pairs` of the two halves, made already.
    With ``dynamic`` ((N, n) bool, :func:`dynamic_beams` of the test half) the same again
    under ``static``, those beams left out: a build scan a moment apart sees the same
    person the test scan does, which no map of the static world can."""
    pairs = rendered_pairs(test, build) if pairs is None else pairs
    if not pairs:
        return {"scans": 0, "rule": rendered_rule(), "note": "no test scan has a build scan near enough"}
    d_floor, d_twin, keep = [], [], []
    for i, _, _, rr, _ in pairs:
        real, sim = test.ranges[i], test_sim[i]
        m = np.isfinite(rr) & np.isfinite(real) & np.isfinite(sim)
        d_floor.append(rr[m] - real[m])
        d_twin.append(sim[m] - real[m])
        keep.append(~dynamic[i][m] if dynamic is not None else np.ones(int(m.sum()), dtype=bool))
    f, t, keep = np.concatenate(d_floor), np.concatenate(d_twin), np.concatenate(keep)

    def both(f, t):
        return {"real_vs_real": {"range_residual_median_m": _stats(f)["median_m"],
                                 "range_residual_p90_m": _stats(f)["p90_m"], "beams": int(f.size)},
                "twin_on_same_beams": {"range_residual_median_m": _stats(t)["median_m"],
                                       "range_residual_p90_m": _stats(t)["p90_m"], "beams": int(t.size)}}

    out = {"scans": len(pairs), "rule": rendered_rule(), "pose_distance_m_median": float(np.median([p[2] for p in pairs])),
           **both(f, t)}
    if dynamic is not None:
        out["static"] = both(f[keep], t[keep])
    return out


def plane_ks(real: np.ndarray, sim: np.ndarray, map_ranges: np.ndarray, plane: np.ndarray) -> dict:
    """Two-sample KS statistic of r − r_map on plane beams, real against sim."""
    from scipy.stats import ks_2samp

    with np.errstate(invalid="ignore"):  # inf - inf off the plane beams
        er = (real - map_ranges)[plane & np.isfinite(real)]
        es = (sim - map_ranges)[plane & np.isfinite(sim)]
    if er.size < 2 or es.size < 2:
        return {"ks_statistic": None, "beams_real": int(er.size), "beams_sim": int(es.size)}
    ks = ks_2samp(er, es)
    return {"ks_statistic": float(ks.statistic), "beams_real": int(er.size), "beams_sim": int(es.size),
            "real_sigma_mad_m": float(1.4826 * np.median(np.abs(er - np.median(er)))),
            "sim_sigma_mad_m": float(1.4826 * np.median(np.abs(es - np.median(es))))}
