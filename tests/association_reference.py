"""TEST-ONLY REFERENCE: the original exhaustive association, kept for comparison.

This is a verbatim copy of ``experiments/association.py`` as it was before the
scalable search (issue 11, part 3): it enumerates every k-clique of every cluster
for each k.  It is not part of the library.  ``tests/test_association.py`` compares
the new :func:`experiments.association.associate` with it on many random cases, and
``benchmarks/association.py`` times the two.  Do not "fix" or speed it up: its job
is to be the old behaviour.

Original module docstring follows.

Association of features seen from several vehicle poses (Section 5, footnote 5).

Adams counts a feature as found again when features detected from different
positions "were within a 1m distance of each other" (footnote 5), and reports how
many were found from all five positions (18) and from at least two.  The paper does
not print a counting rule.  This module fixes one, :func:`associate`, documented
there, with the properties the experiment needs (issue 4):

* each pose contributes at most one feature to a group;
* no feature is in two groups;
* the result does not depend on the order of the poses or of the features within a
  pose, and is deterministic.

Pure numpy/scipy: no simulator, no files, no printing.

Conventions
-----------
* ``points`` is a sequence with one ``(n_i, 2)`` float array per pose: the world-plane
  ``(x, y)`` position of each feature detected from pose ``i`` (m).  ``n_i`` may be 0.
* A *group* is a tuple of ``(pose_index, feature_index)`` pairs, sorted by pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

__all__ = [
    "DEFAULT_RADII",
    "MAX_CANDIDATES",
    "Association",
    "associate",
    "counts_by_radius",
    "check_point_sets",
    "check_radius",
    "check_radii",
]

#: Radii (m) at which issue 4 asks for the counts: footnote 5's 1 m and tighter ones,
#: because at 1 m random points already "repeat" often (reading-the-paper.md).
DEFAULT_RADII = (0.1, 0.2, 0.5, 1.0)

#: Upper bound on the candidate groups enumerated in one cluster.  The rule is exact
#: (it enumerates every candidate), so a radius far larger than the feature spacing
#: would make the enumeration explode; past this bound :func:`associate` refuses
#: rather than running for hours.
MAX_CANDIDATES = 2_000_000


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
    """Validate one ``(n_i, 2)`` array of finite world points per pose.

    Returns float64 copies.  No reshaping: an array that is not 2-D with two
    columns is a ``ValueError`` naming ``name`` and the pose, as is a non-finite
    coordinate.  Fewer than two poses is an error too: nothing can repeat.
    """
    if isinstance(points, np.ndarray) or not isinstance(points, Sequence):
        raise ValueError(
            f"{name} must be a list with one (n_i, 2) array per pose, got {type(points).__name__}"
        )
    if len(points) < 2:
        raise ValueError(f"{name} must hold at least 2 poses, got {len(points)}")
    out = []
    for i, p in enumerate(points):
        arr = np.array(p, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise ValueError(f"{name}[{i}] must have shape (n, 2), got shape {arr.shape}")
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

    ``ValueError`` for a bad radius or bad shapes (see :func:`check_point_sets`), and
    when one cluster would need more than :data:`MAX_CANDIDATES` candidates (a radius
    far beyond the feature spacing).
    """
    r = check_radius(radius)
    pts = check_point_sets(points)
    n_poses = len(pts)
    counts = np.array([len(p) for p in pts], dtype=np.int64)
    n = int(counts.sum())
    labels = [np.full(c, -1, dtype=np.int64) for c in counts]
    if n == 0:
        return _result(r, n_poses, [], labels)

    xy = np.concatenate(pts, axis=0)
    pose = np.repeat(np.arange(n_poses), counts)
    local = np.concatenate([np.arange(c) for c in counts])

    # Canonical order of the features: by (x, y); input order only between exact
    # duplicates.  From here on a feature is its index in this order, and every
    # ordering below compares these indices, never input positions.
    order = np.lexsort((local, pose, xy[:, 1], xy[:, 0]))
    xy, pose, local = xy[order], pose[order], local[order]

    # Cross-pose pairs within the radius.  The tree finds them with a little slack;
    # the exact test uses the same distance formula as the diameters.
    tree = cKDTree(xy)
    pairs = tree.query_pairs(r * (1.0 + 1e-9) + 1e-12, output_type="ndarray")
    if pairs.size:
        pairs = np.sort(pairs, axis=1)
        d = _dist(xy[pairs[:, 0]], xy[pairs[:, 1]])
        keep = (d <= r) & (pose[pairs[:, 0]] != pose[pairs[:, 1]])
        pairs, d = pairs[keep], d[keep]
    if pairs.size == 0:
        return _result(r, n_poses, [], labels)

    # Clusters never share a candidate, so each connected component is solved alone;
    # the global greedy order restricted to one component is the same order.
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    by_comp: dict[int, tuple[list, list]] = {}
    for (a, b), dd in zip(pairs.tolist(), d.tolist()):
        edges, dists = by_comp.setdefault(int(comp[a]), ([], []))
        edges.append((a, b))
        dists.append(dd)

    chosen = []  # (members as sorted canonical indices, diameter)
    for edges, dists in by_comp.values():
        chosen.extend(_solve_component(edges, dists, pose, n_poses))

    # Final order: size desc, diameter asc, sorted coordinates (= canonical ranks).
    chosen.sort(key=lambda g: (-len(g[0]), g[1], g[0]))
    groups, centres, diams = [], [], []
    for gi, (members, diam) in enumerate(chosen):
        by_pose = sorted((int(pose[m]), int(local[m])) for m in members)
        groups.append(tuple(by_pose))
        for p, f in by_pose:
            labels[p][f] = gi
        # Summed in canonical order, so the centre is bit-identical under permutation.
        centres.append(xy[list(members)].sum(axis=0) / len(members))
        diams.append(diam)
    return _result(r, n_poses, groups, labels, centres, diams)


def counts_by_radius(points, radii: Sequence[float] = DEFAULT_RADII) -> list[dict]:
    """:meth:`Association.counts` at each radius, in the order given.

    Returns a list of ``{"radius_m", "repeated_all", "repeated_at_least_two"}`` dicts
    (plain Python values).  Each radius is an independent :func:`associate` run.
    """
    radii = check_radii(radii)
    pts = check_point_sets(points)
    return [associate(pts, r).counts() for r in radii]


# --------------------------------------------------------------------------- helpers


def _dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # sqrt(dx² + dy²), written out so that d(a, b) == d(b, a) exactly.
    dx = a[..., 0] - b[..., 0]
    dy = a[..., 1] - b[..., 1]
    return np.sqrt(dx * dx + dy * dy)


def _solve_component(edges, edge_dist, pose, n_poses):
    """The greedy of :func:`associate` on one connected component.

    ``edges`` are pairs of canonical indices (sorted by coordinate) within the radius,
    ``edge_dist`` their distances (m).  Adjacency is kept as Python-int bitsets over
    the component's local order, which is the canonical order.
    """
    verts = sorted({v for e in edges for v in e})
    pos = {v: i for i, v in enumerate(verts)}
    m = len(verts)
    adj = [0] * m
    for a, b in edges:
        ia, ib = pos[a], pos[b]
        adj[ia] |= 1 << ib
        adj[ib] |= 1 << ia
    vpose = [int(pose[v]) for v in verts]
    pose_mask: dict[int, int] = {}
    for i, p in enumerate(vpose):
        pose_mask[p] = pose_mask.get(p, 0) | (1 << i)
    # Distances of the adjacent pairs only (memory grows with the edges, not m²), as
    # plain floats: the enumeration touches them one at a time.
    dist: list[dict[int, float]] = [{} for _ in range(m)]
    for (a, b), d in zip(edges, edge_dist):
        dist[pos[a]][pos[b]] = d
        dist[pos[b]][pos[a]] = d

    avail = (1 << m) - 1
    chosen = []
    for k in range(min(n_poses, len(pose_mask)), 1, -1):
        # Tightest first; ties by the sorted coordinates, i.e. the canonical indices
        # (members are listed in increasing canonical order).
        cands = sorted(_cliques(k, avail, adj, list(pose_mask.values()), dist))
        for diam, members in cands:
            bits = 0
            for i in members:
                bits |= 1 << i
            if bits & avail == bits:
                avail &= ~bits
                chosen.append((tuple(verts[i] for i in members), diam))
    return chosen


def _cliques(k, avail, adj, pose_masks, dist):
    """Every k-clique among the ``avail`` bits, as ``(diameter, members)``.

    ``members`` is a tuple of increasing local indices.  Adjacency already excludes
    pairs from the same pose, so a clique has at most one feature per pose.
    Branches that cannot reach k distinct poses are cut.  The diameter is carried
    along the recursion: adding ``v`` can only raise it to ``max(dist[v][u])``.
    """
    out = []

    def extend(clique, diam, cand):
        need = k - len(clique)
        if need == 0:
            out.append((diam, tuple(clique)))
            if len(out) > MAX_CANDIDATES:
                raise ValueError(
                    f"radius is too large for the feature density: more than "
                    f"{MAX_CANDIDATES} candidate groups of {k} in one cluster"
                )
            return
        while cand:
            if need > 1 and sum(1 for pm in pose_masks if cand & pm) < need:
                return
            low = cand & -cand
            v = low.bit_length() - 1
            cand ^= low
            # Later vertices only, so each clique is listed once, in increasing order.
            row = dist[v]
            d = diam
            for u in clique:
                if row[u] > d:
                    d = row[u]
            clique.append(v)
            extend(clique, d, cand & adj[v])
            clique.pop()

    extend([], 0.0, avail)
    return out


def _result(r, n_poses, groups, labels, centres=(), diams=()):
    return Association(
        radius=r,
        n_poses=n_poses,
        groups=tuple(groups),
        labels=tuple(labels),
        sizes=np.array([len(g) for g in groups], dtype=np.int64),
        diameters=np.array(diams, dtype=np.float64).reshape(len(groups)),
        centres=np.array(centres, dtype=np.float64).reshape(len(groups), 2),
    )
