"""A simulated run's features against the simulator's truth, over crease angles and tolerances.

The per-scan truth (:func:`gradedge.sim.scan_truth`) depends on the crease angle a
surface must turn by to count; :func:`resolvable_crease_deg` picks the one the scans
resolve, :func:`truth_prf` scores every pose's features against it (precision,
recall, by view dependence and class), :func:`truth_curve` over the grid
:data:`CREASE_GRID_DEG` × :data:`TOLERANCE_GRID_M`, and :func:`scene_truth_summary`
the repeated features at the scene's view-independent edges.  Matching itself is
:mod:`gradedge.experiments.scoring.truth_match`.
"""

from __future__ import annotations

import math

import numpy as np

from gradedge.experiments.scoring.truth_match import match_to_truth, nearest_distance, prf

__all__ = ["CREASE_GRID_DEG", "TOLERANCE_GRID_M", "resolvable_crease_deg", "truth_prf", "coarser_truth", "truth_curve",
           "scene_truth_summary"]


#: The grid of :func:`truth_curve`: crease angles (deg) and match tolerances (m).
CREASE_GRID_DEG = (10.0, 20.0, 30.0, 40.0, 50.0, 60.0)
TOLERANCE_GRID_M = (0.1, 0.2, 0.3, 0.4, 0.5)


def resolvable_crease_deg(scans, lo: float = CREASE_GRID_DEG[0], hi: float = 89.0) -> float:
    """The smallest crease (deg) the scans resolve in one step of a 3σ gate.

    A surface seen at range r with bearing step γ has samples Δs ≈ r γ apart (normal
    incidence).  One sample past a crease that turns the surface by θ, the range
    leaves the continued plane by about Δs tan θ.  Eq. 1 predicts a sample from the
    two before it, r̂ = r₁ r₂ / (2 r₁ cos γ − r₂); to first order ∂r̂/∂r₂ = 2 and
    ∂r̂/∂r₁ = −1 on a plane at normal incidence, so the prediction error of
    independent samples of std σ has variance σ²(1 + 4 + 1) = 6σ².  A 3σ gate (the
    paper's D > 9) sees the crease in one step when Δs tan θ > 3 √6 σ:

        θ_min = arctan(3 √6 σ / (r γ))

    evaluated at the median range and median σ of the valid samples of all scans,
    rounded to the nearest degree and clipped to ``[lo, hi]``.  A smaller crease
    can still be found after several samples, but no longer at its place: it is
    not a discontinuity the sensor resolves at these ranges and noise.  It depends
    on the scans only, never on the detector, so every detector of a comparison is
    scored against the same truth.
    """
    r = np.concatenate([s.ranges[s.valid] for s in scans])
    sigma = np.sqrt(np.concatenate([s.variances[s.valid] for s in scans]))
    gamma = float(np.median([s.angle_increment for s in scans]))
    if r.size == 0:
        return hi
    theta = np.degrees(np.arctan(3.0 * np.sqrt(6.0) * np.median(sigma) / (np.median(r) * gamma)))
    return float(min(hi, max(lo, round(float(theta)))))


def truth_prf(runs, truths, tolerance, side, splits: bool = True) -> tuple[dict, list]:
    """Precision/recall per pose summed over poses, with view and class splits; and
    per run the (m,) labels of the true discontinuity each feature matched.  Without
    ``splits`` only the totals (the same numbers: the matching ignores the labels), and
    no labels: what :func:`truth_curve` needs, 30 times over.

    A jump appears in the per-scan truth on both sides; only the side features are
    placed on is kept, so that one jump is one true discontinuity.
    """
    totals: dict = {}
    labels_per_run = []

    def add(into, metrics):
        for key in ("n_features", "n_truth", "matched"):
            into[key] = into.get(key, 0) + int(metrics[key])

    for run, t in zip(runs, truths):
        t = t.select(t.side != ("far" if side == "near" else "near"))
        if not splits:
            add(totals.setdefault("all", {}), match_to_truth(run.features.xy, t.point, tolerance).metrics)
            continue
        labels = np.where(t.view_dependent, "view_dependent", "view_independent")
        match = match_to_truth(run.features.xy, t.point, tolerance, truth_labels=labels, truth_classes=t.label)
        m = match.metrics
        names = np.array([f"{v}:{c}:{k}" for v, c, k in zip(labels, t.label, t.kind)] + ["none"])
        labels_per_run.append(names[np.where(match.feature_truth >= 0, match.feature_truth, len(t))])
        add(totals.setdefault("all", {}), m)
        for split in ("by_label", "by_class"):
            for key, sub in m.get(split, {}).items():
                add(totals.setdefault(split, {}).setdefault(key, {}), sub)

    def with_ratios(c):
        return {**c, **prf(c["matched"], c["n_features"], c["n_truth"])}

    out = {"tolerance_m": tolerance, **with_ratios(totals.get("all", {"n_features": 0, "n_truth": 0, "matched": 0}))}
    for split in ("by_label", "by_class"):
        out[split] = {k: with_ratios(v) for k, v in sorted(totals.get(split, {}).items())}
    return out, labels_per_run


def coarser_truth(truth, crease_deg: float):
    """``gradedge.sim.scan_truth(scan, scene, crease_deg)`` from the same scan's truth at a smaller
    crease angle, without recomputing it: jump and sky records do not depend on the
    angle, and a crease record (its view dependence and scene point included) depends
    on it only through ``turn > crease_deg``, so dropping the crease records with
    ``turn <= crease_deg`` gives the same records in the same order."""
    return truth.select((truth.kind != "crease") | (truth.turn > math.radians(crease_deg)))


def truth_curve(runs, finest: list, side: str) -> list[dict]:
    """Precision and recall over :data:`CREASE_GRID_DEG` × :data:`TOLERANCE_GRID_M`:
    one ``{"crease_deg", "tolerance_m", "n_features", "n_truth", "matched",
    "precision", "recall", "f1"}`` per point of the grid.  ``finest`` holds each run's
    scan truth at ``CREASE_GRID_DEG[0]``."""
    out = []
    for crease in CREASE_GRID_DEG:
        truths = [coarser_truth(t, crease) for t in finest]
        for tol in TOLERANCE_GRID_M:
            m, _ = truth_prf(runs, truths, tol, side, splits=False)
            out.append({"crease_deg": crease, **{k: m[k] for k in ("tolerance_m", "n_features", "n_truth", "matched",
                                                                   "precision", "recall", "f1")}})
    return out


def scene_truth_summary(scene, runs, visible, tolerance) -> dict:
    """The scene's view-independent edges: the poses each is visible from, and how
    many of those visible from every pose a feature of every pose lies at."""
    T = scene.truth
    n_poses = len(runs)
    found = np.zeros((len(T), n_poses), dtype=bool)
    for p, run in enumerate(runs):
        if len(T) and len(run.features):
            found[:, p] = nearest_distance(T.points, run.features.xy) <= tolerance + T.radius
    repeatable = visible.all(axis=1) if len(T) else np.zeros(0, dtype=bool)
    n_rep = int(repeatable.sum())
    hit = int((repeatable & found.all(axis=1)).sum())
    return {
        "points": [{"x_m": float(T.points[i, 0]), "y_m": float(T.points[i, 1]), "kind": str(T.kind[i]),
                    "object": str(T.object_name[i]), "class": str(T.label[i]),
                    "visible_from": [int(p) for p in np.flatnonzero(visible[i])],
                    "found_from": [int(p) for p in np.flatnonzero(found[i] & visible[i])]} for i in range(len(T))],
        "visible_from_any": int(visible.any(axis=1).sum()) if len(T) else 0,
        "repeatable": n_rep,
        "repeatable_found": hit,
        "repeatable_recall": (hit / n_rep) if n_rep else None,
    }
