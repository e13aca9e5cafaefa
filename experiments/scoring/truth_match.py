"""Scoring detected features against the simulator's true discontinuities (issue 4, step 6).

A simulation knows where the discontinuities are, and which kind each is
(reading-the-paper.md, "The experiment"): *view-independent* ones are properties
of the surface (a wall corner, the end of a wall) and stay put when the sensor
moves; *view-dependent* ones (a tree's silhouette, the start of a shadow) move
with it.  Only the first kind can be found again from five positions.

* :func:`match_to_truth` — precision, recall and F1 of one set of feature points
  against the true points, one-to-one within a tolerance, split by a truth label
  (e.g. view-independent / view-dependent) and by object class.
* :func:`real_groups` — for each association group, whether its centre lies within
  the tolerance of a view-independent true point: which repeated groups are real
  corners, and which are chance.

Pure numpy (scipy's k-d tree only for large sets: :data:`DENSE_MAX_PAIRS`); results are
plain ints, floats, strings and ``None`` (never NaN) so they go straight into ``metrics.json``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gradedge.experiments.scoring.association import check_radius

__all__ = ["DEFAULT_TOLERANCE", "DENSE_MAX_PAIRS", "TruthMatch", "GroupTruth", "match_to_truth", "nearest_distance",
           "real_groups", "prf"]

#: Matching tolerance (m).  Well under footnote 5's 1 m: a true point and a feature
#: 1 m apart are not the same corner, and at the paper's ranges (> 10 m) and 0.25°
#: sweeps the beam spacing is ≳ 0.04 m, so a correctly placed feature lies within a
#: few samples of its true point.
DEFAULT_TOLERANCE = 0.3

#: Split key for features when there is no truth point at all to attribute them to.
NO_TRUTH = "none"


@dataclass(frozen=True, eq=False)
class TruthMatch:
    """One-to-one matching of features to true discontinuities.

    Attributes
    ----------
    tolerance : float
        Largest feature–truth distance of a match (m).
    feature_truth : (n,) int
        Index of the true point each feature is matched to, ``-1`` if unmatched.
    truth_feature : (t,) int
        Index of the feature each true point is matched to, ``-1`` if unmatched.
    distances : (n,) float
        Distance of each feature to its matched true point (m); NaN if unmatched.
    metrics : dict
        Plain-value summary (see :func:`match_to_truth`).
    """

    tolerance: float
    feature_truth: np.ndarray
    truth_feature: np.ndarray
    distances: np.ndarray
    metrics: dict

    @property
    def matched(self) -> int:
        return int(np.count_nonzero(self.feature_truth >= 0))


def match_to_truth(
    features,
    truth,
    tolerance: float = DEFAULT_TOLERANCE,
    *,
    truth_labels=None,
    truth_classes=None,
) -> TruthMatch:
    """Precision, recall and F1 of feature points against true discontinuity points.

    Parameters
    ----------
    features : (n, 2) float
        World-plane positions of the detected features (m); ``n`` may be 0.
    truth : (t, 2) float
        World-plane positions of the true discontinuities (m); ``t`` may be 0.
    tolerance : float
        A feature and a true point farther apart than this (m) never match; finite,
        > 0.  Default :data:`DEFAULT_TOLERANCE`.
    truth_labels : (t,) array, optional
        A label per true point, e.g. ``"view_independent"`` / ``"view_dependent"``;
        gives ``metrics["by_label"]``.  Keys are ``str(label)``.
    truth_classes : (t,) array, optional
        The object class of each true point (``"trees"``, ``"rock"``, ``"enclosure"``,
        ``"wall"`` …); gives ``metrics["by_class"]``.

    Returns
    -------
    TruthMatch

    Matching
    --------
    One-to-one and greedy, nearest pairs first: all feature–truth pairs within
    ``tolerance`` are sorted by distance and accepted in turn unless the feature or the
    true point is already matched.  Equal distances are ordered by the feature's
    ``(x, y)``, then the true point's ``(x, y)``, then input order (only reachable
    for coincident points), so the result does not depend on the order of the
    features.  Greedy is not a maximum matching; in the rare case where a feature
    between two true points takes the nearer one and leaves the other unmatched, it
    counts the way a person reading the plot would.

    Metrics
    -------
    ``precision = matched / n``, ``recall = matched / t``, ``f1 = 2 matched / (n + t)``
    (their harmonic mean where both exist; 0 when there are true points but no
    features, or features but no true points).  ``None`` where a ratio is 0/0.  Each split (``by_label``, ``by_class``) maps a value to ``{"n_truth",
    "n_features", "matched", "precision", "recall", "f1"}``.  Recall of a split counts
    its true points.  Precision needs every *feature* in a split: a matched feature
    belongs to the split of its true point; an **unmatched feature belongs to the
    split of its nearest true point**, at any distance (ties: lowest truth index) —
    a false feature on a wall is charged to the wall.  With no true points at all,
    every feature goes to :data:`NO_TRUTH` (``"none"``).  So the splits' ``n_features``
    add up to ``n`` and their ``matched`` to the total.
    """
    tol = check_radius(tolerance, "tolerance")
    f = _points("features", features)
    t = _points("truth", truth)
    _same_dim("features", f, t)
    labels = _labels("truth_labels", truth_labels, len(t))
    classes = _labels("truth_classes", truth_classes, len(t))
    n, m = len(f), len(t)

    feature_truth = np.full(n, -1, dtype=np.int64)
    truth_feature = np.full(m, -1, dtype=np.int64)
    distances = np.full(n, np.nan)
    if n and m:
        fi, ti = _pairs_within(f, t, tol * (1.0 + 1e-9) + 1e-12)
        d = _dist(f[fi], t[ti])
        keep = d <= tol
        fi, ti, d = fi[keep], ti[keep], d[keep]
        # Nearest first; ties by feature (x, y), truth (x, y), then input order.
        dims = range(f.shape[1] - 1, -1, -1)
        order = np.lexsort((ti, fi) + tuple(t[ti, c] for c in dims) + tuple(f[fi, c] for c in dims) + (d,))
        for k in order:
            a, b = fi[k], ti[k]
            if feature_truth[a] < 0 and truth_feature[b] < 0:
                feature_truth[a], truth_feature[b], distances[a] = b, a, d[k]

    matched = int(np.count_nonzero(feature_truth >= 0))
    metrics: dict = {"tolerance_m": tol, "n_features": n, "n_truth": m, "matched": matched}
    metrics.update(prf(matched, n, m))
    if labels is not None or classes is not None:
        # The true point each feature is charged to: its match, else its nearest.
        charged = _charge(f, t, feature_truth)
        if labels is not None:
            metrics["by_label"] = _splits(labels, charged, truth_feature)
        if classes is not None:
            metrics["by_class"] = _splits(classes, charged, truth_feature)
    return TruthMatch(tol, feature_truth, truth_feature, distances, metrics)


@dataclass(frozen=True, eq=False)
class GroupTruth:
    """Which association groups lie at a view-independent true discontinuity.

    Attributes
    ----------
    tolerance : float
        Largest centre–truth distance for a group to count as real (m).
    nearest : (g,) int
        Index into ``truth`` of the nearest view-independent true point of each
        group centre; ``-1`` if there is none.
    distance : (g,) float
        Distance to it (m); ``inf`` if there is none.
    real : (g,) bool
        ``distance <= tolerance``.
    """

    tolerance: float
    nearest: np.ndarray
    distance: np.ndarray
    real: np.ndarray

    def summary(self, select=None) -> dict:
        """Plain-value counts, over all groups or the ``(g,) bool`` ``select`` ones.

        ``{"tolerance_m", "groups", "real", "not_real", "real_fraction",
        "distinct_corners"}``: ``real_fraction`` is ``None`` for no groups;
        ``distinct_corners`` counts the different true points the real groups lie
        at (two groups at one corner count once there).
        """
        if select is None:
            select = np.ones(self.real.shape, dtype=bool)
        select = np.asarray(select)
        if select.dtype != bool or select.shape != self.real.shape:
            raise ValueError(
                f"select must be a bool array of shape {self.real.shape}, "
                f"got {select.dtype} {select.shape}"
            )
        real = self.real & select
        g, k = int(select.sum()), int(real.sum())
        return {
            "tolerance_m": self.tolerance,
            "groups": g,
            "real": k,
            "not_real": g - k,
            "real_fraction": (k / g) if g else None,
            "distinct_corners": int(np.unique(self.nearest[real]).size),
        }


def real_groups(centres, truth, view_independent, tolerance: float = DEFAULT_TOLERANCE) -> GroupTruth:
    """Whether each group centre lies within ``tolerance`` of a view-independent true point.

    Parameters
    ----------
    centres : (g, 2) float
        Group centres (m), e.g. :attr:`gradedge.experiments.scoring.association.Association.centres`.
    truth : (t, 2) float
        True discontinuity points (m).
    view_independent : (t,) bool
        Which true points are properties of the surface (stay put as the sensor
        moves); only these can make a group real.
    tolerance : float
        Finite, > 0 (m).

    Returns
    -------
    GroupTruth

    Not one-to-one: two groups at the same corner are both real (the association
    already keeps a pose's features apart; see ``distinct_corners`` in
    :meth:`GroupTruth.summary`).  Nearest-point ties go to the lowest truth index.
    """
    tol = check_radius(tolerance, "tolerance")
    c = _points("centres", centres)
    t = _points("truth", truth)
    _same_dim("centres", c, t)
    vi = np.asarray(view_independent)
    if vi.dtype != bool or vi.shape != (len(t),):
        raise ValueError(
            f"view_independent must be a bool array of shape ({len(t)},) (one per truth "
            f"point), got {vi.dtype} {vi.shape}"
        )
    idx = np.flatnonzero(vi)
    nearest = np.full(len(c), -1, dtype=np.int64)
    distance = np.full(len(c), np.inf)
    if len(c) and idx.size:
        j, d = _nearest(c, t[idx])
        nearest, distance = idx[j], d
    return GroupTruth(tol, nearest, distance, distance <= tol)


# --------------------------------------------------------------------------- helpers


def _points(name, value) -> np.ndarray:
    arr = np.array(value, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise ValueError(f"{name} must have shape (n, 2) or (n, 3) (world x, y[, z] in m), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must hold finite coordinates (m)")
    return arr


def _same_dim(name, a, truth):
    if len(a) and len(truth) and a.shape[1] != truth.shape[1]:
        raise ValueError(f"{name} have {a.shape[1]} coordinates and truth {truth.shape[1]}: both must be x, y or x, y, z")


def _labels(name, value, t):
    if value is None:
        return None
    arr = np.asarray(value)
    if arr.shape != (t,):
        raise ValueError(f"{name} must have shape ({t},), one per truth point, got shape {arr.shape}")
    return np.array([str(v) for v in arr.tolist()], dtype=object)


def _dist(a, b):
    return np.sqrt(((a - b) ** 2).sum(axis=1))


#: Largest ``n * m`` for which the pairs of points within a radius, and the nearest
#: points, are found from the table of all ``n * m`` distances (in blocks of at most
#: this many) rather than with scipy's k-d tree.  The table costs 6-13 ns a pair on
#: 100-1000 points a side, the tree 1-3 ns on 300-1000 (load 1.3), but the tree needs
#: scipy, a 0.35 s import that the default run, whose sets are tens of points, then
#: need not make; at this limit a call costs at most about 3 ms.  Both give the same
#: results (``tests/test_truth.py``).
DENSE_MAX_PAIRS = 250_000


def _squared_table(a, b):
    """(n, m) float: squared distances between the rows of ``a`` (n, d) and ``b`` (m, d),
    summed over the coordinates in order, as ``((a - b) ** 2).sum()`` sums a row."""
    d2 = None
    for c in range(a.shape[1]):
        dc = a[:, c, None] - b[None, :, c]
        d2 = dc * dc if d2 is None else d2 + dc * dc
    return d2


def _pairs_within(a, b, r, dense=None):
    """``(i, j)``, (k,) int64 each: a superset of the pairs with ``|a[i] - b[j]| <= r``.

    ``a`` (n, d) and ``b`` (m, d) float (m); ``r`` (m) > 0.  Callers recompute each
    pair's distance and filter it themselves, so the pairs' order and a pair a hair
    beyond ``r`` do not matter.  ``dense`` None chooses by size
    (:data:`DENSE_MAX_PAIRS`); True or False forces the table or scipy's tree.
    """
    if dense is None:
        dense = len(a) * len(b) <= DENSE_MAX_PAIRS
    if not dense:
        from scipy.spatial import cKDTree

        pairs = cKDTree(a).query_ball_tree(cKDTree(b), r)
        i = np.fromiter((i for i, js in enumerate(pairs) for _ in js), dtype=np.int64)
        j = np.fromiter((j for js in pairs for j in js), dtype=np.int64)
        return i, j
    # 1 + 1e-9: the rounding of the squares and of r**2 must not drop a pair the
    # caller's own distance keeps
    r2 = (r * (1.0 + 1e-9)) ** 2
    out_i, out_j = [np.zeros(0, dtype=np.int64)], [np.zeros(0, dtype=np.int64)]
    block = max(1, DENSE_MAX_PAIRS // max(1, len(b)))
    for s in range(0, len(a), block):
        i, j = np.nonzero(_squared_table(a[s : s + block], b) <= r2)
        out_i.append(i + s)
        out_j.append(j)
    return np.concatenate(out_i).astype(np.int64, copy=False), np.concatenate(out_j).astype(np.int64, copy=False)


def nearest_distance(q, pts, dense=None) -> np.ndarray:
    """(n,) float: distance (m) from each row of ``q`` (n, d) to the nearest row of
    ``pts`` (m, d), m >= 1: the same floats as scipy's ``cKDTree(pts).query(q)[0]``.

    ``dense`` None chooses by size (:data:`DENSE_MAX_PAIRS`); True or False forces
    the table or scipy's tree.  Both arrays must be finite, with 2 or 3 coordinates
    (the same number), and ``pts`` not empty (ValueError naming the argument).
    """
    q = _points("q", q)
    pts = _points("pts", pts)
    if len(pts) == 0:
        raise ValueError("pts must hold at least one point: there is no nearest one in an empty set")
    if len(q) and q.shape[1] != pts.shape[1]:
        raise ValueError(f"q has {q.shape[1]} coordinates and pts {pts.shape[1]}: both must be x, y or x, y, z")
    if dense is None:
        dense = len(q) * len(pts) <= DENSE_MAX_PAIRS
    if not dense:
        from scipy.spatial import cKDTree

        return cKDTree(pts).query(q, k=1)[0]
    out = np.empty(len(q))
    block = max(1, DENSE_MAX_PAIRS // max(1, len(pts)))
    for s in range(0, len(q), block):
        # sqrt is monotonic: the root of the least square is the least distance
        out[s : s + block] = np.sqrt(_squared_table(q[s : s + block], pts).min(axis=1))
    return out


def _nearest(q, pts):
    """Index of and distance to the nearest of ``pts`` for each ``q``; ties → lowest index."""
    # Dense blocks of the distance table rather than a tree: exact ties and index
    # order are then explicit (argmin takes the first), and memory stays bounded.
    j = np.empty(len(q), dtype=np.int64)
    dmin = np.empty(len(q))
    block = max(1, 2_000_000 // max(1, len(pts)))
    for s in range(0, len(q), block):
        d = np.sqrt(_squared_table(q[s : s + block], pts))
        j[s : s + block] = np.argmin(d, axis=1)
        dmin[s : s + block] = d[np.arange(len(d)), j[s : s + block]]
    return j, dmin


def _charge(f, t, feature_truth):
    """The true point each feature is charged to for split precision (-1: no truth)."""
    charged = feature_truth.copy()
    un = np.flatnonzero(charged < 0)
    if un.size and len(t):
        charged[un] = _nearest(f[un], t)[0]
    return charged


def _ratio(a, b):
    return (a / b) if b else None


def prf(matched, n_features, n_truth) -> dict:
    """Precision, recall and F1 from counts; None where a ratio is 0/0."""
    # F1 = 2pr/(p + r) = 2·matched/(n + t): also defined when one ratio is 0/0.
    return {
        "precision": _ratio(matched, n_features),
        "recall": _ratio(matched, n_truth),
        "f1": _ratio(2 * matched, n_features + n_truth),
    }


def _splits(values, charged, truth_feature) -> dict:
    feat_value = np.array(
        [values[c] if c >= 0 else NO_TRUTH for c in charged.tolist()], dtype=object
    )
    out = {}
    for v in sorted(set(values.tolist()) | set(feat_value.tolist())):
        in_truth = values == v
        n_truth = int(in_truth.sum())
        matched = int(np.count_nonzero(truth_feature[in_truth] >= 0))
        n_features = int(np.count_nonzero(feat_value == v))
        out[v] = {"n_truth": n_truth, "n_features": n_features, "matched": matched}
        out[v].update(prf(matched, n_features, n_truth))
    return out
