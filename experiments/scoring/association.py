"""Association of features seen from several vehicle poses (Section 5, footnote 5).

Adams counts a feature as found again when features detected from different
positions "were within a 1m distance of each other" (footnote 5), and reports how
many were found from all five positions (18) and from at least two.  The paper does
not print a counting rule.  This module fixes one, :func:`associate`, documented
there, with the properties the experiment needs (issue 4):

* each pose contributes at most one feature to a group;
* no feature is in two groups;
* the result does not depend on the order of the poses or of the features within a
  pose, and is deterministic.

Pure numpy/scipy: no simulator, no files, no printing.  :func:`repeat_counts` runs
on the optional compiled greedy :mod:`gradedge.experiments.scoring._assoc` when it is built
(:data:`KERNEL` ``== "c"``), with the same counts; this module stays the reference
and the fallback.

Entry points: :func:`associate` (one radius, the full result),
:func:`associate_radii` (several radii sharing one pair search) and
:func:`repeat_counts` (only the two counts, for the chance baseline's many draws).

Conventions
-----------
* ``points`` is a sequence with one ``(n_i, d)`` float array per pose (``d`` = 2 or 3): the world
  ``(x, y)`` or ``(x, y, z)`` position of each feature detected from pose ``i`` (m).
  ``n_i`` may be 0.
* A *group* is a tuple of ``(pose_index, feature_index)`` pairs, sorted by pose.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from gradedge.experiments.scoring import assoc_dispatch, clusters
from gradedge.experiments.scoring.assoc_dispatch import ASSOC_UNAVAILABLE, batch_threads
from gradedge.experiments.scoring.cliques import budget_message

__all__ = [
    "DEFAULT_RADII",
    "MAX_CANDIDATES",
    "repeat_counts_batch",
    "batch_threads",
    "KERNEL",
    "ASSOC_UNAVAILABLE",
    "Association",
    "associate",
    "associate_radii",
    "repeat_counts",
    "counts_by_radius",
    "check_point_sets",
    "check_radius",
    "check_radii",
]


#: Radii (m) at which issue 4 asks for the counts: footnote 5's 1 m and tighter ones,
#: because at 1 m random points already "repeat" often (reading-the-paper.md).
DEFAULT_RADII = (0.1, 0.2, 0.5, 1.0)

#: Most search nodes (colourings of a candidate set) the search of
#: :func:`gradedge.experiments.scoring.cliques.solve` may visit in one round (one group size) of
#: one cluster, the same count on both kernels.
#: The search is exact and usually cheap (a 50-pose scene's busiest round takes a few
#: thousand nodes), but its worst case is exponential; past this bound
#: :func:`associate` refuses rather than running for hours (about 1 s of compiled
#: search, a minute of Python).
MAX_CANDIDATES = 2_000_000

#: Most candidate groups (joins tried included) :func:`gradedge.experiments.scoring.clusters._enumerate`
#: lists before it gives up and leaves the radius to the search of
#: :func:`gradedge.experiments.scoring.cliques.solve`.  Listing is the fastest way when there are
#: few candidates (a handful of poses, as in the chance baseline); past this it is the
#: search that scales.
ENUMERATION_LIMIT = 50_000

#: What :func:`repeat_counts`, :func:`associate_radii` and :func:`associate` run on: ``"c"`` when the compiled greedy
#: :mod:`gradedge.experiments.scoring._assoc` is built (and ``GRADEDGE_KERNEL=python`` is not set), else
#: ``"python"``.  Read at each call, so it can be switched (the tests force each path).
#: The compiled path gives the same groups and counts its search nodes as this
#: module's search does, so it raises past :data:`MAX_CANDIDATES` exactly where that
#: search would.  (This module lists the candidates instead of searching when they are
#: few, :data:`ENUMERATION_LIMIT`, and listing never raises; the compiled path always
#: searches.  No input is known where the two differ: the busiest round of 550 random
#: cases took at most a fifth of the nodes listing would take rows.)  Inputs too large
#: for its bitsets (``MAX_POINTS`` in ``_assoc.c``) run here.
KERNEL = "c" if assoc_dispatch.built() and os.environ.get("GRADEDGE_KERNEL", "auto") != "python" else "python"


def check_radius(radius, name: str = "radius") -> float:
    """``radius`` as a float, or ``ValueError`` unless it is a finite number > 0 (m)."""
    if isinstance(radius, bool):
        raise ValueError(f"{name} must be a finite number > 0 (m), got {radius!r}")
    try:
        value = float(radius)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number > 0 (m), got {radius!r}") from None
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be a finite number > 0 (m), got {radius!r}")
    return value


def check_radii(radii, name: str = "radii") -> tuple[float, ...]:
    """A radius or sequence of radii (m) as a tuple of floats; ``ValueError`` if empty or bad."""
    if isinstance(radii, (int, float, np.floating, np.integer)):
        radii = (radii,)
    try:
        radii = tuple(radii)
    except TypeError:
        raise ValueError(f"{name} must be a sequence of numbers > 0 (m), got {radii!r}") from None
    if not radii:
        raise ValueError(f"{name} must hold at least one radius (m)")
    return tuple(check_radius(r, f"{name}[{i}]") for i, r in enumerate(radii))


def check_point_sets(points, name: str = "points") -> list[np.ndarray]:
    """Validate one ``(n_i, d)`` array of finite world points per pose.

    ``d`` is 2 (world plane, x y) or 3 (x y z), the same for every pose.  Returns
    float64 copies.  No reshaping: an array that is not 2-D with ``d`` columns is a
    ``ValueError`` naming ``name`` and the pose, as is a non-finite coordinate.
    Fewer than two poses is an error too: nothing can repeat.
    """
    if isinstance(points, np.ndarray) or not isinstance(points, Sequence):
        raise ValueError(
            f"{name} must be a list with one (n_i, d) array per pose, got {type(points).__name__}"
        )
    if len(points) < 2:
        raise ValueError(f"{name} must hold at least 2 poses, got {len(points)}")
    out = []
    dim = None
    for i, p in enumerate(points):
        arr = np.array(p, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] not in (2, 3) or (dim is not None and arr.shape[1] != dim):
            want = f"(n, {dim})" if dim is not None else "(n, 2) or (n, 3)"
            raise ValueError(f"{name}[{i}] must have shape {want}, got shape {arr.shape}")
        dim = arr.shape[1]
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}[{i}] must hold finite coordinates (m)")
        out.append(arr)
    return out


@dataclass(frozen=True, eq=False)
class Association:
    """Features of several poses grouped by :func:`associate`.

    Attributes
    ----------
    radius : float
        The radius used (m): every pair in a group is within it.
    n_poses : int
        Number of poses (including poses with no features).
    groups : tuple of tuple of (int, int)
        Each group as ``(pose_index, feature_index)`` pairs sorted by pose; at least 2
        pairs, at most one per pose.  Ordered by size (largest first), then diameter
        (tightest first), then the sorted coordinates of the members — an order that
        does not depend on the input order.  ``labels`` refers to this order.
    labels : tuple of (n_i,) int arrays
        For each pose, the index into ``groups`` of each of its features, ``-1`` for a
        feature in no group.
    sizes : (g,) int
        Number of poses in each group.
    diameters : (g,) float
        Largest pairwise distance within each group (m), ``<= radius``.
    centres : (g, 2) float
        Mean world position of each group's members (m).
    """

    radius: float
    n_poses: int
    groups: tuple
    labels: tuple
    sizes: np.ndarray
    diameters: np.ndarray
    centres: np.ndarray

    @property
    def repeated_all(self) -> int:
        """Groups with one feature from every pose."""
        return int(np.count_nonzero(self.sizes == self.n_poses))

    @property
    def repeated_at_least_two(self) -> int:
        """Groups with features from at least two poses (this includes the all-pose ones)."""
        return int(self.sizes.size)

    def size_counts(self) -> dict[int, int]:
        """Number of groups of each size 2 … ``n_poses`` (zeros included)."""
        return {k: int(np.count_nonzero(self.sizes == k)) for k in range(2, self.n_poses + 1)}

    def counts(self) -> dict:
        """The counts as plain Python values, ready for ``metrics.json``."""
        return {
            "radius_m": self.radius,
            "repeated_all": self.repeated_all,
            "repeated_at_least_two": self.repeated_at_least_two,
        }


def associate(points, radius: float = 1.0) -> Association:
    """Group features seen from different poses (complete linkage, greedy by size).

    Parameters
    ----------
    points : sequence of (n_i, 2) float arrays
        World-plane feature positions (m), one array per pose; at least 2 poses.
    radius : float
        Footnote 5's coincidence distance (m), finite and > 0.  Default 1 m.

    Returns
    -------
    Association

    The rule
    --------
    A *candidate* is a set of features, at most one from each pose, **every pair** of
    which lies within ``radius`` (distance ``<= radius``): complete linkage, because
    the paper's features "were within a 1m distance of each other", not of a centre.
    A chain a–b–c with a and c farther apart than ``radius`` is therefore never one
    group.  Groups are then chosen greedily:

    1. Let ``k`` = number of poses.  Among the features not yet in a group, list every
       candidate of exactly ``k`` features.
    2. Sort them by diameter (largest pairwise distance), tightest first; break equal
       diameters by comparing the members' coordinates, sorted lexicographically by
       ``(x, y)``, as tuples.  Accept each candidate in that order unless one of its
       features is already in an accepted group.
    3. Decrease ``k`` by one and repeat down to ``k = 2``.

    So groups seen from every pose are formed first (this is what the experiment
    scores, and it keeps a feature from being spent on a pair when it could complete
    an all-pose group), and each accepted group is maximal: no unused feature of a
    missing pose is within ``radius`` of all its members.  Greedy is not guaranteed to
    find the largest possible number of all-pose groups (that is a multi-dimensional
    assignment problem); it takes the tightest first, which is what a person marking
    Fig. 12 by eye would do.

    Counts: :attr:`Association.repeated_all` is the number of groups with a feature
    from every pose (Fig. 12's stars); :attr:`Association.repeated_at_least_two` the
    number of all groups, i.e. of size >= 2, the all-pose ones included (stars and
    circles).

    Order independence: candidates, diameters and the tie-break use coordinates only,
    never the position of a pose or feature in the input.  The one exception is
    points that coincide exactly: candidates with identical sorted coordinates are
    ordered by (pose index, feature index), so permuting the input can only swap
    which of two coincident points is used.  Distances are computed as
    ``sqrt(dx² + dy²)`` from the coordinates, which is symmetric bit for bit.

    How it is computed: the same groups by one of two exact paths.  When the inputs
    have few candidates in all (at most :data:`ENUMERATION_LIMIT`, typical of a
    handful of poses), they are listed with array operations (:func:`gradedge.experiments.scoring.clusters._enumerate`)
    and the rule is applied to the list (:func:`gradedge.experiments.scoring.clusters._greedy_listed`).  Otherwise steps
    1–2 are not carried out literally (listing is exponential in the number of
    poses): a search finds, for each ``k``, the candidates in the order step 2 would
    accept them, tightest first, without listing the others (:func:`gradedge.experiments.scoring.cliques.solve`, which
    also says why it gives the same groups).  Both are tested against the original
    exhaustive code (pinned by its results: ``tests/fixtures/association.json.gz``).

    ``ValueError`` for a bad radius or bad shapes (see :func:`check_point_sets`), and
    when the search for groups of one size in one cluster would visit more than
    :data:`MAX_CANDIDATES` search nodes (a radius far beyond the feature spacing).
    """
    r = check_radius(radius)
    pts = check_point_sets(points)
    if KERNEL == "c" and assoc_dispatch.built():
        got = _c_associate(pts, (r,))
        if got is not None:
            return got[r]
    return _associate_at(_prepare(pts, r), r)


def associate_radii(points, radii: Sequence[float] = DEFAULT_RADII) -> dict[float, Association]:
    """:func:`associate` at several radii, sharing the pair search.

    Parameters
    ----------
    points : sequence of (n_i, 2) float arrays
        As for :func:`associate` (m).
    radii : float or sequence of float
        Radii (m), each finite and > 0.

    Returns
    -------
    dict of float to Association
        Keyed by radius (as ``float``) in the order given (a repeated radius appears
        once); each value equal, group for group, to ``associate(points, radius)``.

    The cross-pose pairs are found once, with one KD-tree query at the largest radius,
    and sorted by distance; the pairs within a smaller radius are a prefix of that
    list, so each radius costs only its own grouping.
    """
    radii_t = check_radii(radii)
    pts = check_point_sets(points)
    if KERNEL == "c" and assoc_dispatch.built():
        got = _c_associate(pts, radii_t)
        if got is not None:
            return got
    prep = _prepare(pts, max(radii_t))
    out: dict[float, Association] = {}
    for r in radii_t:
        if r not in out:
            out[r] = _associate_at(prep, r)
    return out


def repeat_counts(points, radii: Sequence[float] = DEFAULT_RADII) -> tuple[np.ndarray, np.ndarray]:
    """The two counts of :func:`associate` at each radius, without building the groups.

    Parameters
    ----------
    points : sequence of (n_i, 2) float arrays
        As for :func:`associate` (m).
    radii : float or sequence of float
        Radii (m), each finite and > 0; repeats allowed.

    Returns
    -------
    repeated_all : (r,) int64
        ``associate(points, radii[j]).repeated_all`` for each ``j``.
    repeated_at_least_two : (r,) int64
        ``associate(points, radii[j]).repeated_at_least_two`` for each ``j``.

    This is the chance baseline's inner loop (many random draws × radii), so it skips
    labels, centres and group tuples and shares the pair search between radii like
    :func:`associate_radii`.  When :data:`KERNEL` is ``"c"`` the whole computation
    (canonical order, pairs, the greedy at every radius) runs in the compiled
    :mod:`gradedge.experiments.scoring._assoc`, ~15–20× faster on the chance baseline's draws, with
    the same counts (the search of :func:`gradedge.experiments.scoring.cliques.solve` written out in C, distances by
    :func:`gradedge.experiments.scoring.clusters.dist`'s formula and order); otherwise this module's listing or search.
    Same ``ValueError`` cases as :func:`associate`.
    """
    radii_t = check_radii(radii)
    pts = check_point_sets(points)
    if KERNEL == "c" and assoc_dispatch.built():
        got = assoc_dispatch.compiled_counts(pts, radii_t, MAX_CANDIDATES)
        if got is not None:
            return got
    return _py_counts(pts, radii_t)


def _prepare(pts: list[np.ndarray], r_max: float) -> clusters.Prepared:
    """:func:`~gradedge.experiments.scoring.clusters.prepare` with this module's limits as they are now."""
    return clusters.prepare(pts, r_max, ENUMERATION_LIMIT, MAX_CANDIDATES)


def _c_associate(pts: list[np.ndarray], radii_t: tuple[float, ...]) -> dict[float, Association] | None:
    """:func:`associate_radii` with the groups of the compiled search, or ``None`` (too
    large for its bitsets: run the Python path); built by :func:`_assemble` exactly as
    from Python's groups."""
    got = assoc_dispatch.compiled_groups(pts, radii_t, MAX_CANDIDATES)
    if got is None:
        return None
    prep, per_r = got
    return {r: _assemble(prep, r, chosen) for r, chosen in per_r.items()}


def _py_counts(pts: list[np.ndarray], radii_t: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """:func:`repeat_counts` on this module's search (checked input)."""
    prep = _prepare(pts, max(radii_t))
    n_all = np.zeros(len(radii_t), dtype=np.int64)
    n_two = np.zeros(len(radii_t), dtype=np.int64)
    done: dict[float, tuple[int, int]] = {}
    for j, r in enumerate(radii_t):
        if r not in done:
            sizes = clusters.group_sizes(prep, r)
            done[r] = (int(np.count_nonzero(sizes == prep.n_poses)), int(sizes.size))
        n_all[j], n_two[j] = done[r]
    return n_all, n_two


def repeat_counts_batch(xy, counts: Sequence[int], radii: Sequence[float] = DEFAULT_RADII
                        ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`repeat_counts` of many point sets of the same sizes, in one call.

    Parameters
    ----------
    xy : (draws, n, d) float array
        ``draws`` point sets (m), each the ``n = sum(counts)`` points of every pose
        one after the other (pose 0's ``counts[0]`` points first); ``d`` is 2 or 3.
    counts : sequence of int
        Points per pose, at least 2 poses.
    radii : float or sequence of float
        Radii (m), each finite and > 0.

    Returns
    -------
    repeated_all, repeated_at_least_two : (draws, r) int64
        Row ``t`` is ``repeat_counts`` of point set ``t``.

    The chance baseline's draws: with :mod:`gradedge.experiments.scoring._assoc` built, one compiled
    call per thread runs them (:func:`batch_threads`; a draw too large for its bitsets
    goes to the Python path, as in :func:`repeat_counts`); otherwise a loop over
    :func:`repeat_counts`.
    """
    radii_t = check_radii(radii)
    arr = np.asarray(xy, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[2] not in (2, 3):
        raise ValueError(f"xy must have shape (draws, n, 2) or (draws, n, 3), got shape {arr.shape}")
    ks = [int(k) for k in counts]
    if len(ks) < 2 or min(ks) < 0 or sum(ks) != arr.shape[1]:
        raise ValueError(f"counts must give at least 2 poses of >= 0 points summing to xy's n = {arr.shape[1]}, "
                         f"got {list(counts)!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("xy must hold finite coordinates (m)")
    draws = arr.shape[0]
    n_all = np.zeros((draws, len(radii_t)), dtype=np.int64)
    n_two = np.zeros((draws, len(radii_t)), dtype=np.int64)
    starts = np.cumsum([0] + ks)

    def split(t):
        return [arr[t, starts[i]:starts[i + 1]] for i in range(len(ks))]

    if KERNEL == "c" and assoc_dispatch.built() and draws:
        uniq = list(dict.fromkeys(radii_t))
        flat = np.ascontiguousarray(arr).reshape(-1)
        for t, rows in enumerate(assoc_dispatch.batch_rows(flat, arr.shape[1] * arr.shape[2], arr.shape[2], ks, uniq,
                                                                 draws, MAX_CANDIDATES)):
            if isinstance(rows, int):  # past the search budget in round `rows`
                raise ValueError(budget_message(rows, MAX_CANDIDATES))
            if rows is None:  # too many points for the compiled search: the Python path
                n_all[t], n_two[t] = _py_counts(split(t), radii_t)
                continue
            n_all[t], n_two[t] = assoc_dispatch.rows_to_counts(rows, uniq, radii_t)
        return n_all, n_two
    for t in range(draws):
        n_all[t], n_two[t] = repeat_counts(split(t), radii_t)
    return n_all, n_two


def counts_by_radius(points, radii: Sequence[float] = DEFAULT_RADII) -> list[dict]:
    """:meth:`Association.counts` at each radius, in the order given.

    Returns a list of ``{"radius_m", "repeated_all", "repeated_at_least_two"}`` dicts
    (plain Python values), the numbers :func:`associate` gives at each radius
    (computed by :func:`repeat_counts`).
    """
    radii_t = check_radii(radii)
    n_all, n_two = repeat_counts(points, radii_t)
    return [
        {"radius_m": r, "repeated_all": int(a), "repeated_at_least_two": int(t)}
        for r, a, t in zip(radii_t, n_all, n_two)
    ]


def _associate_at(prep: clusters.Prepared, r: float) -> Association:
    """:func:`associate` at radius ``r`` (m) <= the radius ``prep`` was built for."""
    return _assemble(prep, r, clusters.groups(prep, r))


def _assemble(prep: clusters.Prepared, r: float, chosen: list) -> Association:
    """The :class:`Association` of the groups ``chosen`` at radius ``r`` (m).

    ``chosen``: (members as sorted canonical indices, diameter) per group, in any
    order; ``prep`` needs ``n_poses``, ``counts`` and the canonical ``xy``, ``pose``,
    ``local``.
    """
    n_poses = prep.n_poses
    labels = [np.full(c, -1, dtype=np.int64) for c in prep.counts]
    # Final order: size desc, diameter asc, sorted coordinates (= canonical ranks).
    chosen.sort(key=lambda g: (-len(g[0]), g[1], g[0]))
    pose, local, xy = prep.pose, prep.local, prep.xy
    groups, centres, diams = [], [], []
    for gi, (members, diam) in enumerate(chosen):
        by_pose = sorted((int(pose[m]), int(local[m])) for m in members)
        groups.append(tuple(by_pose))
        for p, f in by_pose:
            labels[p][f] = gi
        # Summed in canonical order, so the centre is bit-identical under permutation.
        centres.append(xy[list(members)].sum(axis=0) / len(members))
        diams.append(diam)
    return _result(r, n_poses, groups, labels, centres, diams, dim=xy.shape[1])


def _result(r, n_poses, groups, labels, centres=(), diams=(), dim=2):
    return Association(
        radius=r,
        n_poses=n_poses,
        groups=tuple(groups),
        labels=tuple(labels),
        sizes=np.array([len(g) for g in groups], dtype=np.int64),
        diameters=np.array(diams, dtype=np.float64).reshape(len(groups)),
        centres=np.array(centres, dtype=np.float64).reshape(len(groups), dim),
    )
