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
on the optional compiled greedy :mod:`experiments._assoc` when it is built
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

from gradedge.experiments.cpus import usable_cpus

try:  # the optional compiled counts of repeat_counts (setup.py; exact port, see _assoc.c)
    from gradedge.experiments import _assoc

    #: Why :mod:`experiments._assoc` is not used, or ``None`` when it is importable.
    ASSOC_UNAVAILABLE: str | None = None
except ImportError as exc:  # not built (no C compiler at install), or a CPU it refuses: the Python path
    _assoc = None
    ASSOC_UNAVAILABLE = str(exc) or "not built"

__all__ = [
    "DEFAULT_RADII",
    "MAX_CANDIDATES",
    "repeat_counts_batch",
    "batch_threads",
    "KERNEL",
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

#: Most search nodes (colourings of a candidate set) the search of :func:`_solve` may
#: visit in one round (one group size) of one cluster, the same count on both kernels.
#: The search is exact and usually cheap (a 50-pose scene's busiest round takes a few
#: thousand nodes), but its worst case is exponential; past this bound
#: :func:`associate` refuses rather than running for hours (about 1 s of compiled
#: search, a minute of Python).
MAX_CANDIDATES = 2_000_000

#: Most candidate groups (joins tried included) :func:`_enumerate` lists before it
#: gives up and leaves the radius to the search of :func:`_solve`.  Listing is the
#: fastest way when there are few candidates (a handful of poses, as in the
#: chance baseline); past this it is the search that scales.
ENUMERATION_LIMIT = 50_000

#: What :func:`repeat_counts`, :func:`associate_radii` and :func:`associate` run on: ``"c"`` when the compiled greedy
#: :mod:`experiments._assoc` is built (and ``GRADEDGE_KERNEL=python`` is not set), else
#: ``"python"``.  Read at each call, so it can be switched (the tests force each path).
#: The compiled path gives the same groups and counts its search nodes as this
#: module's search does, so it raises past :data:`MAX_CANDIDATES` exactly where that
#: search would.  (This module lists the candidates instead of searching when they are
#: few, :data:`ENUMERATION_LIMIT`, and listing never raises; the compiled path always
#: searches.  No input is known where the two differ: the busiest round of 550 random
#: cases took at most a fifth of the nodes listing would take rows.)  Inputs too large
#: for its bitsets (``MAX_POINTS`` in ``_assoc.c``) run here.
KERNEL = "c" if _assoc is not None and os.environ.get("GRADEDGE_KERNEL", "auto") != "python" else "python"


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
    handful of poses), they are listed with array operations (:func:`_enumerate`)
    and the rule is applied to the list (:func:`_greedy_listed`).  Otherwise steps
    1–2 are not carried out literally (listing is exponential in the number of
    poses): a search finds, for each ``k``, the candidates in the order step 2 would
    accept them, tightest first, without listing the others (:func:`_solve`, which
    also says why it gives the same groups).  Both are tested against the original
    exhaustive code (pinned by its results: ``tests/fixtures/association.json.gz``).

    ``ValueError`` for a bad radius or bad shapes (see :func:`check_point_sets`), and
    when the search for groups of one size in one cluster would visit more than
    :data:`MAX_CANDIDATES` search nodes (a radius far beyond the feature spacing).
    """
    r = check_radius(radius)
    pts = check_point_sets(points)
    if KERNEL == "c" and _assoc is not None:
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
    if KERNEL == "c" and _assoc is not None:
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
    :mod:`experiments._assoc`, ~15–20× faster on the chance baseline's draws, with
    the same counts (the search of :func:`_solve` written out in C, distances by
    :func:`_dist`'s formula and order); otherwise this module's listing or search.
    Same ``ValueError`` cases as :func:`associate`.
    """
    radii_t = check_radii(radii)
    pts = check_point_sets(points)
    if KERNEL == "c" and _assoc is not None:
        got = _c_counts(pts, radii_t)
        if got is not None:
            return got
    return _py_counts(pts, radii_t)


def _py_counts(pts: list[np.ndarray], radii_t: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """:func:`repeat_counts` on this module's search (checked input)."""
    prep = _prepare(pts, max(radii_t))
    n_all = np.zeros(len(radii_t), dtype=np.int64)
    n_two = np.zeros(len(radii_t), dtype=np.int64)
    done: dict[float, tuple[int, int]] = {}
    for j, r in enumerate(radii_t):
        if r not in done:
            sizes = _group_sizes(prep, r)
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

    The chance baseline's draws: with :mod:`experiments._assoc` built, one compiled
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

    if KERNEL == "c" and _assoc is not None and draws:
        uniq = list(dict.fromkeys(radii_t))
        flat = np.ascontiguousarray(arr).reshape(-1)
        for t, rows in enumerate(_batch_rows(flat, arr.shape[1] * arr.shape[2], arr.shape[2], ks, uniq, draws)):
            if isinstance(rows, int):  # past the search budget in round `rows`
                raise ValueError(_budget_message(rows))
            if rows is None:  # too many points for the compiled search: the Python path
                n_all[t], n_two[t] = _py_counts(split(t), radii_t)
                continue
            n_all[t], n_two[t] = _rows_to_counts(rows, uniq, radii_t)
        return n_all, n_two
    for t in range(draws):
        n_all[t], n_two[t] = repeat_counts(split(t), radii_t)
    return n_all, n_two


#: Draws per thread below which :func:`repeat_counts_batch` does not split a batch.
_MIN_DRAWS_PER_THREAD = 8


def batch_threads() -> int:
    """Threads :func:`repeat_counts_batch` splits a compiled batch over.

    ``GRADEDGE_THREADS`` if set (an integer >= 1), else the CPUs this process may run
    on, at most 8.  The compiled search releases the GIL, so the threads run at once;
    each draw's counts do not depend on how the draws are split.
    """
    raw = os.environ.get("GRADEDGE_THREADS", "").strip()
    if raw:
        try:
            value = int(raw)
        except ValueError:
            value = 0
        if value < 1:
            raise ValueError(f"GRADEDGE_THREADS must be an integer >= 1, got {raw!r}")
        return value
    return min(8, usable_cpus())


def _batch_rows(flat: np.ndarray, per_draw: int, dim: int, ks: list[int], uniq: list[float], draws: int) -> list:
    """The compiled batch's per-draw results, the draws split over :func:`batch_threads`."""
    workers = min(batch_threads(), draws // _MIN_DRAWS_PER_THREAD)
    limit = int(MAX_CANDIDATES)
    if workers <= 1:
        return _assoc.repeat_counts_batch(flat, dim, ks, uniq, limit, draws)
    from concurrent.futures import ThreadPoolExecutor

    cuts = [draws * w // workers for w in range(workers + 1)]

    def part(w: int) -> list:
        lo, hi = cuts[w], cuts[w + 1]
        return _assoc.repeat_counts_batch(flat[lo * per_draw:hi * per_draw], dim, ks, uniq, limit, hi - lo)

    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="gradedge-assoc") as pool:
        return [rows for rows_w in pool.map(part, range(workers)) for rows in rows_w]


def _c_counts(pts: list[np.ndarray], radii_t: tuple[float, ...]):
    """:func:`repeat_counts` on :mod:`experiments._assoc`, or ``None`` to run the Python path.

    ``None`` when the input is too large for the compiled bitsets.  ``ValueError``
    past :data:`MAX_CANDIDATES` search nodes, where the Python search raises too.
    """
    uniq = list(dict.fromkeys(radii_t))
    xy = np.concatenate(pts, axis=0)
    rows = _assoc.repeat_counts(xy.reshape(-1), xy.shape[1], [len(p) for p in pts], uniq, int(MAX_CANDIDATES))
    if isinstance(rows, int):  # past the search budget in round `rows`, as the Python search counts it
        raise ValueError(_budget_message(rows))
    if rows is None:
        return None
    return _rows_to_counts(rows, uniq, radii_t)


def _rows_to_counts(rows, uniq: list[float], radii_t: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The compiled rows (per unique radius, group counts by size 2 .. n_poses) as the
    (all poses, at least two) counts per requested radius."""
    by_r = {r: (row[-1] if row else 0, sum(row)) for r, row in zip(uniq, rows)}
    return (np.array([by_r[r][0] for r in radii_t], dtype=np.int64),
            np.array([by_r[r][1] for r in radii_t], dtype=np.int64))


def _c_associate(pts: list[np.ndarray], radii_t: tuple[float, ...]):
    """:func:`associate_radii` with the groups from :mod:`experiments._assoc`, or ``None``.

    The compiled greedy returns the canonical order and, per radius, the accepted
    groups as (sorted canonical members, diameter) — what :func:`_groups` returns —
    and :func:`_assemble` builds the result from them exactly as from Python's.
    ``None`` or ``ValueError`` as for :func:`_c_counts`.
    """
    uniq = list(dict.fromkeys(radii_t))
    xy = np.concatenate(pts, axis=0)
    got = _assoc.groups(xy.reshape(-1), xy.shape[1], [len(p) for p in pts], uniq, int(MAX_CANDIDATES))
    if isinstance(got, int):
        raise ValueError(_budget_message(got))
    if got is None:
        return None
    order, per_r = got
    order = np.array(order, dtype=np.int64)
    prep = _Prepared()
    counts = np.array([len(p) for p in pts], dtype=np.int64)
    prep.n_poses, prep.counts = len(pts), counts
    pose = np.repeat(np.arange(len(pts)), counts)
    local = np.arange(len(pose)) - np.repeat(np.cumsum(counts) - counts, counts)
    prep.xy, prep.pose, prep.local = xy[order], pose[order], local[order]
    return {r: _assemble(prep, r, chosen) for r, chosen in zip(uniq, per_r)}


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


# --------------------------------------------------------------------------- helpers


def _dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # sqrt(dx² + dy² [+ dz²]), summed coordinate by coordinate in a fixed order, so
    # that d(a, b) == d(b, a) exactly ((−x)² == x² in floating point).
    dx = a[..., 0] - b[..., 0]
    total = dx * dx
    for c in range(1, a.shape[-1]):
        dc = a[..., c] - b[..., c]
        total = total + dc * dc
    return np.sqrt(total)


class _Prepared:
    """Validated points in canonical order and their cross-pose pairs up to a radius.

    Attributes: ``n_poses``; ``counts`` (n_poses,) features per pose; ``xy`` (n, 2)
    positions (m), ``pose`` (n,) and ``local`` (n,) input indices, all in canonical
    order; ``a``, ``b`` (E,) canonical indices of each pair (``a < b``) and ``d`` (E,)
    its distance (m), sorted by ``(d, a, b)``, every cross-pose pair with
    ``d <= r_max``; ``lex`` the same pairs as ``(a, b, d, by_d)`` in ``(a, b)`` order,
    with ``by_d`` the permutation from that order to ``(d, a, b)``.
    """

    __slots__ = ("n_poses", "counts", "xy", "pose", "local", "a", "b", "d", "lex", "r_max", "_levels")

    def levels(self):
        """The listed candidates (:func:`_enumerate`), or ``None`` if too many; cached."""
        if self._levels is None:
            self._levels = _enumerate(self, min(ENUMERATION_LIMIT, MAX_CANDIDATES)) or False
        return self._levels or None

    def n_pairs(self, r: float) -> int:
        # Pairs are sorted by distance: those within r are a prefix.
        return int(np.searchsorted(self.d, r, side="right"))


def _prepare(pts: list[np.ndarray], r_max: float) -> _Prepared:
    """Canonical order and the sorted cross-pose pairs within ``r_max`` (m)."""
    prep = _Prepared()
    n_poses = len(pts)
    counts = np.array([len(p) for p in pts], dtype=np.int64)
    prep.n_poses, prep.counts = n_poses, counts
    prep.r_max, prep._levels = r_max, None
    n = int(counts.sum())
    empty_i = np.zeros(0, dtype=np.int64)
    if n == 0:
        prep.xy, prep.pose, prep.local = np.zeros((0, pts[0].shape[1])), empty_i, empty_i
        prep.a, prep.b, prep.d = empty_i, empty_i, np.zeros(0)
        prep.lex = (empty_i, empty_i, np.zeros(0), empty_i)
        return prep
    xy = np.concatenate(pts, axis=0)
    pose = np.repeat(np.arange(n_poses), counts)
    local = np.concatenate([np.arange(c) for c in counts])

    # Canonical order of the features: by (x, y); input order only between exact
    # duplicates.  From here on a feature is its index in this order, and every
    # ordering below compares these indices, never input positions.
    order = np.lexsort((local, pose) + tuple(xy[:, c] for c in range(xy.shape[1] - 1, -1, -1)))
    xy, pose, local = xy[order], pose[order], local[order]
    prep.xy, prep.pose, prep.local = xy, pose, local

    # Cross-pose pairs within the radius.  The tree finds them with a little slack;
    # the exact test uses the same distance formula as the diameters.
    from scipy.spatial import cKDTree  # here, not at import: the compiled path and the CLI's start-up need no scipy

    pairs = cKDTree(xy).query_pairs(r_max * (1.0 + 1e-9) + 1e-12, output_type="ndarray")
    if pairs.size:
        pairs = np.sort(pairs, axis=1)
        d = _dist(xy[pairs[:, 0]], xy[pairs[:, 1]])
        keep = (d <= r_max) & (pose[pairs[:, 0]] != pose[pairs[:, 1]])
        a, b, d = pairs[keep, 0].astype(np.int64), pairs[keep, 1].astype(np.int64), d[keep]
        # Two orders of the pairs: lexicographic (a, b), which :func:`_enumerate`
        # extends from, and (d, a, b), the greedy's order for pairs and the order in
        # which the search of :func:`_solve` adds edges.  Integer sorts, then a
        # stable one by distance: much cheaper than a lexsort with a float key.
        lex = np.argsort(a * n + b)
        a, b, d = a[lex], b[lex], d[lex]
        by_d = np.argsort(d, kind="stable")
        prep.lex = (a, b, d, by_d)
        prep.a, prep.b, prep.d = a[by_d], b[by_d], d[by_d]
    else:
        prep.a, prep.b, prep.d = empty_i, empty_i, np.zeros(0)
        prep.lex = (empty_i, empty_i, np.zeros(0), empty_i)
    return prep


def _associate_at(prep: _Prepared, r: float) -> Association:
    """:func:`associate` at radius ``r`` (m) <= the radius ``prep`` was built for."""
    return _assemble(prep, r, _groups(prep, r))


def _assemble(prep: _Prepared, r: float, chosen: list) -> Association:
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


#: Below this many live candidates :func:`_greedy_listed` walks them one by one.
_SEQUENTIAL_BELOW = 48


class _Levels:
    """Every candidate of every size within ``r_max``, for reuse at smaller radii.

    ``by_size[k]`` is ``(members, diam)``: ``members`` (q, k) int canonical indices,
    increasing along each row; ``diam`` (q,) float diameters (m); rows sorted by
    ``(diam, members)`` — the order of step 2 of the rule.  The candidates at a
    radius ``r <= r_max`` are those with ``diam <= r``: a prefix of each size.
    """

    __slots__ = ("by_size",)


def _enumerate(prep: _Prepared, limit: int) -> _Levels | None:
    """List the candidates of ``prep`` size by size; ``None`` past ``limit`` rows.

    Apriori-style join, in array operations: two k-candidates that differ only in
    their last member, ``(P, u)`` and ``(P, w)`` with ``u < w``, make the
    (k+1)-candidate ``(P, u, w)`` exactly when ``u``–``w`` is a pair; every
    (k+1)-candidate arises once this way.  Its diameter is the largest of the two
    diameters and ``d(u, w)`` — the pair's own distance, so candidates and diameters
    are exactly the reference's.  Rows are kept in lexicographic order (siblings
    are then contiguous, and joining them in order keeps the next size
    lexicographic), so a stable sort by diameter gives step 2's order.
    """
    la, lb, ld, _ = prep.lex
    n = len(prep.pose)
    levels = _Levels()
    levels.by_size = {}
    if la.size == 0:
        return levels
    levels.by_size[2] = (np.stack([prep.a, prep.b], axis=1), prep.d)
    keys = la * n + lb  # increasing: the pairs are in (a, b) order
    members, diam = np.stack([la, lb], axis=1), ld
    total, k = members.shape[0], 2
    while k < prep.n_poses and members.shape[0] > 1:
        # Sibling groups: runs of rows with the same first k-1 members.
        q = members.shape[0]
        new_group = np.ones(q, dtype=bool)
        new_group[1:] = (members[1:, :-1] != members[:-1, :-1]).any(axis=1)
        starts = np.flatnonzero(new_group)
        ends = np.append(starts[1:], q)
        end_of_row = np.repeat(ends, ends - starts)
        cnt = end_of_row - np.arange(q) - 1  # later siblings of each row
        n_join = int(cnt.sum())
        if n_join == 0:
            break
        if total + n_join > limit:
            return None
        i = np.repeat(np.arange(q), cnt)
        j = np.arange(n_join) + np.repeat(np.arange(q) + 1 - (np.cumsum(cnt) - cnt), cnt)
        u, w = members[i, -1], members[j, -1]
        pos = np.searchsorted(keys, u * n + w)
        pos[pos == keys.size] = 0
        ok = keys[pos] == u * n + w
        i, j, pos = i[ok], j[ok], pos[ok]
        if i.size == 0:
            break
        members = np.concatenate([members[i], members[j, -1:]], axis=1)
        diam = np.maximum(np.maximum(diam[i], diam[j]), ld[pos])
        total += i.size
        k += 1
        s = np.argsort(diam, kind="stable")
        levels.by_size[k] = (members[s], diam[s])
    return levels


def _greedy_listed(levels: _Levels, r: float, n: int, want_members: bool):
    """The rule at radius ``r`` (m) on listed candidates of ``n`` features.

    Returns the accepted groups as ``(members, diameter)`` (sorted canonical indices)
    if ``want_members``, else ``(k, number of groups of size k)`` pairs.  Sizes from
    the largest down; within a size the candidates in step 2's order, each accepted
    if it shares no feature with one accepted before — the rule, literally.
    """
    used_b = bytearray(n)
    used = np.frombuffer(used_b, dtype=np.uint8)  # a view: both see every write
    counts, chosen = [], []
    for k in sorted(levels.by_size, reverse=True):
        members, diam = levels.by_size[k]
        q = int(np.searchsorted(diam, r, side="right"))
        if not q:
            continue
        # Candidates that meet a larger group can never be accepted: drop them in
        # one array operation.
        live = np.flatnonzero(~used[members[:q]].any(axis=1))
        acc = []
        # While many are left, rounds of the parallel form of the same greedy: a
        # live candidate that comes first (in step 2's order) among the live ones
        # at each of its features is accepted by the sequential rule too — all that
        # precede it and overlap it are already rejected — and accepting it rejects
        # those that overlap it.  Each round settles most of the candidates at once.
        while live.size > _SEQUENTIAL_BELOW:
            rows = members[live]
            first = np.full(n, q, dtype=np.int64)
            np.minimum.at(first, rows.ravel(), np.repeat(live, k))
            win = (first[rows] == live[:, None]).all(axis=1)
            used[rows[win].ravel()] = 1
            acc.extend(live[win].tolist())
            live = live[~used[rows].any(axis=1)]
        # The few left: the rule literally, in order.
        for t, row in zip(live.tolist(), members[live].tolist()):
            for v in row:
                if used_b[v]:
                    break
            else:
                for v in row:
                    used_b[v] = 1
                acc.append(t)
        if want_members:
            chosen.extend(zip(map(tuple, members[acc].tolist()), diam[acc].tolist()))
        else:
            counts.append((k, len(acc)))
    return chosen if want_members else counts


def _split(prep: _Prepared, r: float):
    """Cluster structure of the graph at radius ``r`` (m), cheapest cases first.

    Returns ``(iso, comps)``.  ``iso`` (p,) int: indices, into the sorted pairs, of
    the pairs whose two features have no other pair (a cluster of two).  ``comps``:
    the other clusters as ``(verts, e_idx)`` — ``verts`` (m,) canonical indices,
    increasing; ``e_idx`` (e,) indices of their pairs in the sorted order — with
    ``m >= 3``, in increasing order of their smallest vertex.
    """
    e = prep.n_pairs(r)
    a, b = prep.a[:e], prep.b[:e]
    n = len(prep.pose)
    deg = np.bincount(a, minlength=n) + np.bincount(b, minlength=n)
    lone = (deg[a] == 1) & (deg[b] == 1)
    iso = np.flatnonzero(lone)
    rest = np.flatnonzero(~lone)
    if rest.size == 0:
        return iso, []
    ra, rb = a[rest], b[rest]
    verts = np.unique(np.concatenate((ra, rb)))
    ia = np.searchsorted(verts, ra)
    ib = np.searchsorted(verts, rb)
    lab = _components(len(verts), ia, ib)
    # Group vertices and pairs by cluster; stable sorts keep the canonical order of
    # the vertices and the (d, a, b) order of the pairs within each cluster.
    v_order = np.argsort(lab, kind="stable")
    v_lab = lab[v_order]
    v_cut = np.flatnonzero(np.diff(v_lab)) + 1
    e_lab = lab[ia]
    e_order = np.argsort(e_lab, kind="stable")
    e_cut = np.flatnonzero(np.diff(e_lab[e_order])) + 1
    comps = list(zip(np.split(verts[v_order], v_cut), np.split(rest[e_order], e_cut)))
    return iso, comps


def _components(n: int, ia: np.ndarray, ib: np.ndarray) -> np.ndarray:
    """(n,) cluster label of each vertex of the graph with edges ``ia``–``ib``.

    The label is the smallest vertex index of the cluster.  Min-label propagation
    with pointer jumping, in array operations: a handful of passes for the short,
    chain-like clusters of a scan, and no per-call overhead of a sparse matrix.
    """
    lab = np.arange(n)
    while True:
        lo = np.minimum(lab[ia], lab[ib])
        new = lab.copy()
        np.minimum.at(new, ia, lo)
        np.minimum.at(new, ib, lo)
        # Pointer jumping: a label is a vertex of the same cluster with a smaller
        # index, so following it can only help.
        while True:
            nxt = new[new]
            if np.array_equal(nxt, new):
                break
            new = nxt
        if np.array_equal(new, lab):
            return lab
        lab = new


def _groups(prep: _Prepared, r: float) -> list[tuple[tuple[int, ...], float]]:
    """Every group at radius ``r`` as (sorted canonical members, diameter (m))."""
    levels = prep.levels()
    if levels is not None:
        return _greedy_listed(levels, r, len(prep.pose), True)
    iso, comps = _split(prep, r)
    a, b, d = prep.a, prep.b, prep.d
    out = [((x, y), dd) for x, y, dd in zip(a[iso].tolist(), b[iso].tolist(), d[iso].tolist())]
    for verts, e_idx in comps:
        m, e = len(verts), len(e_idx)
        if e == m * (m - 1) // 2:
            # Every two features paired: one group of all (the largest edge comes last).
            out.append((tuple(verts.tolist()), float(d[e_idx[-1]])))
        elif m == 3:
            # A chain of three: the tighter pair wins (first in (d, a, b) order).
            t = e_idx[0]
            out.append(((int(a[t]), int(b[t])), float(d[t])))
        else:
            ea = np.searchsorted(verts, a[e_idx])
            eb = np.searchsorted(verts, b[e_idx])
            for members, diam in _solve(m, prep.pose[verts].tolist(), ea, eb, d[e_idx], prep.n_poses):
                out.append((tuple(verts[list(members)].tolist()), diam))
    return out


def _group_sizes(prep: _Prepared, r: float) -> np.ndarray:
    """(g,) int sizes of the groups at radius ``r`` (m), in no particular order."""
    levels = prep.levels()
    if levels is not None:
        per_size = _greedy_listed(levels, r, len(prep.pose), False)
        ks = np.array([k for k, _ in per_size], dtype=np.int64)
        return np.repeat(ks, np.array([c for _, c in per_size], dtype=np.int64))
    iso, comps = _split(prep, r)
    sizes = [np.full(len(iso), 2, dtype=np.int64)]
    other = []
    for verts, e_idx in comps:
        m, e = len(verts), len(e_idx)
        if e == m * (m - 1) // 2:
            other.append(m)
        elif m == 3:
            other.append(2)
        else:
            ea = np.searchsorted(verts, prep.a[e_idx])
            eb = np.searchsorted(verts, prep.b[e_idx])
            other.extend(len(g) for g, _ in _solve(m, prep.pose[verts].tolist(), ea, eb,
                                                    prep.d[e_idx], prep.n_poses))
    sizes.append(np.array(other, dtype=np.int64))
    return np.concatenate(sizes)


# --------------------------------------------------------------------------- the search


def _solve(m, vpose, ea, eb, ed, n_poses):
    """The greedy of :func:`associate` on one cluster, without listing candidates.

    Parameters
    ----------
    m : int
        Vertices (features) of the cluster, numbered ``0 … m-1`` in canonical order.
    vpose : list of int
        Pose of each vertex.
    ea, eb : (e,) int arrays
        The cluster's pairs within the radius (``ea < eb``), sorted by ``(ed, ea, eb)``.
    ed : (e,) float array
        Their distances (m).
    n_poses : int
        Number of poses of the whole input.

    Returns
    -------
    list of (tuple of int, float)
        Each accepted group as increasing vertex numbers and its diameter (m).

    Why this equals the rule
    ------------------------
    A candidate is a clique of the graph ``G_r`` of the pairs (features of one pose
    are never paired, so a clique has at most one feature per pose).  For one ``k``,
    "sort every candidate by (diameter, members) and accept each that is disjoint
    from those accepted" accepts exactly the smallest remaining candidate, again and
    again: each accepted candidate is the smallest one disjoint from all accepted
    before it.  So it is enough to find the smallest k-clique among the unused
    vertices, repeatedly — never to list all of them.

    The diameter of a clique is its longest pair, so the tightest k-clique appears
    first when pairs are added in increasing distance: processing the pairs in sorted
    order, with the graph ``G_d`` of the pairs up to distance ``d``, a k-clique with
    diameter ``d`` contains a pair ``(u, v)`` of length ``d`` and ``k - 2`` common
    neighbours of ``u`` and ``v`` in ``G_d`` forming a clique.  For each pair of the
    current distance, :func:`_round` finds the lexicographically first such clique
    (:func:`_lex_first`); the smallest over the pairs of equal distance is accepted,
    and the same distance is searched again until nothing is left at it.  Accepting
    only removes vertices, so a later candidate never has a smaller diameter, and
    one pass over the pairs in increasing distance does a whole round ``k``.  Cliques
    keep members in increasing vertex number = canonical index, so the tie-break is
    the reference's.

    Rounds that would accept nothing are not run: before each, the largest clique
    among the unused vertices (:func:`_clique_number`, an exact branch and bound) is
    found, up to ``k``; rounds above it are empty, so ``k`` drops to it at once.  A
    round then searches only the vertices with at least ``k - 1`` unused neighbours
    (:func:`_peel`, the ``(k-1)``-core).  Every search is a branch and bound on a
    greedy colouring (:func:`_exists`), exact for any cluster; its worst case is
    still exponential, so each round (its clique bound and its searches) counts the
    search nodes it visits and raises ``ValueError`` past :data:`MAX_CANDIDATES`.

    ``k = 2`` is the pairs in ``(d, a, b)`` order, each accepted if both are unused.
    """
    ea_l, eb_l, ed_l = ea.tolist(), eb.tolist(), ed.tolist()
    adj = [0] * m
    for a, b in zip(ea_l, eb_l):
        adj[a] |= 1 << b
        adj[b] |= 1 << a
    by_pose: dict[int, int] = {}
    for i, p in enumerate(vpose):
        by_pose[p] = by_pose.get(p, 0) | (1 << i)
    pose_masks = [by_pose[p] for p in sorted(by_pose)]
    avail = (1 << m) - 1
    chosen: list = []
    k = min(n_poses, len(pose_masks))
    while k >= 3:
        budget = _Budget(k, pose_masks)
        k = _clique_number(avail, adj, k, budget)
        if k < 3:
            break
        core = _peel(avail, adj, k - 1)
        left = _round(k, core, ea, eb, ed, chosen, budget)
        avail &= ~(core & ~left)  # what the round used; the rest of the core stays unused
        k -= 1
    # k = 2: the pairs in (d, a, b) order, each accepted if both features are unused.
    for a, b, d in zip(ea_l, eb_l, ed_l):
        if avail >> a & 1 and avail >> b & 1:
            avail &= ~((1 << a) | (1 << b))
            chosen.append(((a, b), d))
    return chosen


class _Budget:
    """Search nodes of one round of :func:`_solve`, refused past :data:`MAX_CANDIDATES`.

    Also carries the cluster's ``pose_masks`` (the vertices of each pose, in pose
    order), which the pose bound of :func:`_exists` reads.
    """

    __slots__ = ("k", "nodes", "limit", "pose_masks")

    def __init__(self, k: int, pose_masks: list):
        self.k, self.nodes, self.limit, self.pose_masks = k, 0, MAX_CANDIDATES, pose_masks

    def node(self) -> None:
        self.nodes += 1
        if self.nodes > self.limit:
            raise ValueError(_budget_message(self.k, self.limit))


def _budget_message(k: int, limit: int | None = None) -> str:
    return (f"radius is too large for the feature density: the search for groups of up to {k} features in "
            f"one cluster visited more than {MAX_CANDIDATES if limit is None else limit} search nodes")


def _bits(s: int) -> list[int]:
    """The set bits of ``s``, increasing."""
    out = []
    while s:
        low = s & -s
        out.append(low.bit_length() - 1)
        s ^= low
    return out


def _peel(s: int, adj: list, need: int) -> int:
    """The largest subset of ``s`` in which every vertex has ``>= need`` neighbours."""
    changed = True
    while changed:
        changed = False
        rest = s
        while rest:
            low = rest & -rest
            rest ^= low
            if (adj[low.bit_length() - 1] & s).bit_count() < need:
                s ^= low
                changed = True
    return s


def _colour_order(p: int, adj) -> list[tuple[int, int]]:
    """A greedy colouring of ``p``: ``(vertex, colour)`` pairs in colour order.

    Each colour class takes the lowest uncoloured vertex, then the lowest one adjacent
    to none in the class; colours are 1, 2, …  Vertices of one class are pairwise
    non-adjacent, so a clique among the vertices up to one of colour ``c`` (in this
    order) has at most ``c`` members: the bound of :func:`_exists` and
    :func:`_clique_number`.
    """
    order = []
    c = 0
    u = p
    while u:
        c += 1
        q = u
        while q:
            low = q & -q
            v = low.bit_length() - 1
            u ^= low
            q ^= low
            q &= ~adj[v]
            order.append((v, c))
    return order


def _exists(p: int, need: int, adj, budget: _Budget) -> bool:
    """Whether ``p`` holds a ``need``-clique of ``adj``.

    Branch and bound on the colour order (Tomita and Seki's MCQ, as a decision): the
    vertices are tried from the last colour down, each with its neighbours among the
    vertices before it, and the search stops at a vertex whose colour is below
    ``need``; and a set whose features come from fewer than ``need`` poses is refused
    before any colouring.
    """
    if need <= 0:
        return True
    if need == 1:
        return p != 0
    if p.bit_count() < need:
        return False
    # Features of one pose are never paired: a clique has one per pose at most.
    # Cheaper than the colouring, and it refutes most failing searches.
    seen = 0
    for mask in budget.pose_masks:
        if mask & p:
            seen += 1
            if seen >= need:
                break
    else:
        return False
    budget.node()
    order = _colour_order(p, adj)
    for i in range(len(order) - 1, -1, -1):
        v, c = order[i]
        if c < need:
            return False
        if _exists(p & adj[v], need - 1, adj, budget):
            return True
        p &= ~(1 << v)
    return False


def _clique_number(p: int, adj, upper: int, budget: _Budget) -> int:
    """The size of the largest clique of ``adj`` in ``p`` when it is at most ``upper``.

    MCQ's branch and bound, stopped as soon as a clique of ``upper`` or more vertices is
    found (the result is then that clique's size, which may exceed ``upper``).
    :func:`_solve` passes an ``upper`` no clique can exceed: the poses of the cluster,
    then one less than the round just finished, which left no clique of its size.
    """
    best = 0

    def expand(p: int, size: int) -> bool:
        """Search p with ``size`` members chosen; True once ``upper`` is reached."""
        nonlocal best
        budget.node()
        order = _colour_order(p, adj)
        for i in range(len(order) - 1, -1, -1):
            v, c = order[i]
            if size + c <= best:
                return False
            q = p & adj[v]
            if q:
                if expand(q, size + 1):
                    return True
            elif size + 1 > best:
                best = size + 1
            if best >= upper:
                return True
            p &= ~(1 << v)
        return False

    if p and upper > 0:
        expand(p, 0)
    return best


def _greedy_first(p: int, need: int, adj) -> list[int] | None:
    """The lexicographically first ``need``-clique of ``adj`` in ``p``, if greed finds it.

    Takes the vertices of ``p`` in increasing order, each one adjacent to all taken so
    far.  If that reaches ``need`` members they are the lexicographically first
    ``need``-clique: the lowest vertex is its first member as soon as it has any
    completion (greed found one), and so on for each next member among the common
    neighbours above.  ``None`` when greed stops short (there may still be one).
    """
    out = []
    while p:
        low = p & -p
        v = low.bit_length() - 1
        out.append(v)
        if len(out) == need:
            return out
        p &= adj[v] & ~((low << 1) - 1)
    return None


def _lex_first(p: int, need: int, adj, budget: _Budget) -> list[int] | None:
    """The lexicographically first ``need``-clique (``need >= 1``) of ``adj`` in ``p``.

    Members increasing, or ``None``.  Each member is the lowest vertex that still has
    a completion among its common neighbours above it: found by greed
    (:func:`_greedy_first`, no search) where it can be, else decided by
    :func:`_exists`.
    """
    got = _greedy_first(p, need, adj)
    if got is not None:
        return got
    if not _exists(p, need, adj, budget):
        return None
    out = []
    while need > 1:
        rest = p
        while rest:
            low = rest & -rest
            rest ^= low
            v = low.bit_length() - 1
            q = p & adj[v] & ~((low << 1) - 1)
            got = _greedy_first(q, need - 1, adj)
            if got is not None:
                return out + [v] + got
            if _exists(q, need - 1, adj, budget):
                out.append(v)
                p, need = q, need - 1
                break
        else:  # not reached: _exists found one
            raise AssertionError("no clique where _exists found one")
    out.append((p & -p).bit_length() - 1)
    return out


def _round(k, core, ea, eb, ed, chosen, budget: _Budget) -> int:
    """One round ``k`` of :func:`_solve`: accept k-cliques of ``core``, tightest first.

    Appends ``(members, diameter)`` to ``chosen``; returns the vertices of ``core``
    left unused.
    """
    in_core = np.zeros(int(core.bit_length()), dtype=bool)
    in_core[_bits(core)] = True
    inside = np.zeros(len(ea), dtype=bool)
    ok = (ea < in_core.size) & (eb < in_core.size)
    inside[ok] = in_core[ea[ok]] & in_core[eb[ok]]
    sel = np.flatnonzero(inside)
    A, B, D = ea[sel].tolist(), eb[sel].tolist(), ed[sel].tolist()

    adj_t = dict.fromkeys(_bits(core), 0)  # adjacency of G_d: the pairs added so far
    need = k - 2
    avail = core

    def seed(a, b):
        """Smallest k-clique of ``G_d`` among unused vertices containing pair a–b."""
        if not (avail >> a & 1 and avail >> b & 1):
            return None
        p = adj_t[a] & adj_t[b] & avail
        if p.bit_count() < need:
            return None
        sub = _lex_first(p, need, adj_t, budget)
        if sub is None:
            return None
        sub.extend((a, b))
        return tuple(sorted(sub))

    n_sel, i = len(D), 0
    while i < n_sel:
        d, j = D[i], i
        # All pairs of this distance join G_d before any is searched: a clique of
        # diameter d may need several of them.
        while j < n_sel and D[j] == d:
            a, b = A[j], B[j]
            adj_t[a] |= 1 << b
            adj_t[b] |= 1 << a
            j += 1
        found = {}
        for t in range(i, j):
            c = seed(A[t], B[t])
            if c is not None:
                found[t] = c
        while found:
            t = min(found, key=found.__getitem__)
            members = found.pop(t)
            bits = 0
            for v in members:
                bits |= 1 << v
            avail &= ~bits
            chosen.append((members, d))
            # Candidates that shared a vertex are gone; their pairs may still have
            # another clique at this distance.  Disjoint ones are still the smallest
            # for their pair (removing vertices creates no clique).
            for t2 in [t2 for t2, c in found.items() if any(bits >> v & 1 for v in c)]:
                del found[t2]
                c = seed(A[t2], B[t2])
                if c is not None:
                    found[t2] = c
        i = j
    return avail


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
