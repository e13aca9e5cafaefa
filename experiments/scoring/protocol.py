"""Per-feature repeatability: one-to-one, over what both poses see, at matched density,
chance-corrected, with intervals.

The protocol of the keypoint literature (Mikolajczyk et al. 2005; for 3-D keypoints
Salti, Tombari & Di Stefano 2011, with Rey-Otero et al.'s care for redundant
detections), on a window of scans of one place from ``P`` poses:

1. **Suppression.**  Each scan's features are thinned to one per place: in order of
   strength (strongest first, ties in a fixed pseudo-random order of their sample
   indices), a feature is kept when no kept one lies within the matching radius ε.
   Free features (an edge against no return) are left out: they are reported apart,
   never in the headline.
2. **Matched density.**  Of the kept features the ``N`` strongest, for ``N`` in
   :data:`COUNTS` (``None``: all); a scan with fewer uses all of them and says so.
3. **Pairs, one-to-one, visible.**  For every pair of poses ``(i, j)``: ``A`` = the
   selected features of scan i whose place is visible from pose j, ``B`` = those of
   scan j visible from pose i; ``A`` and ``B`` are matched one to one within ε,
   greedily by distance (the closest pair first, ties by index);
   **rate** = matches / min(|A|, |B|) — the same both ways.  A pair where either set
   is empty has no rate.  A window's rate is the mean over its pairs with one.
4. **Chance, two ways** (each over ``draws`` seeded draws of the whole window):
   *uniform*: in every scan as many features as the detector's selection holds, drawn
   uniformly over the scan's candidate samples and thinned as in 1 (random order,
   kept when no kept one lies within ε, until the count is reached): the same
   density after suppression; *rotated*: the detector's own selection shifted by a
   random number of samples along the scan (its structure — spacing, clusters — kept,
   its places not), samples landing on no return dropped.  The headline's chance is the
   stricter (higher) of the two.
5. **κ = (rate − chance) / (1 − chance)**: 0 for a detector that is as good as random
   placement, 1 for one whose every visible feature is found again.

Intervals
---------
Pairs of one window share their scans, so a bootstrap over pairs is too narrow (a
random detector's interval then excludes 0).  What varies between repetitions of
the experiment is the window: a log's windows, a simulated scene's noise
realisations (so a scene's interval speaks for its poses and its sensor noise, not
for other poses).  κ is recomputed on windows resampled with replacement (rate and both
chance levels from the same resample), :data:`BOOTSTRAP` times, and its 95 % interval is
κ ± t · SE from those replicates
(:func:`~gradedge.experiments.scoring.protocol_stats.interval`: their percentiles would be too
narrow with few windows), never narrower than ±1.96 times the spread of the chance
draws' rates over the same windows divided by (1 − chance) — the sampling noise of a
random placement at this density, which a bootstrap of a few windows whose rates
happen to agree cannot see — and clipped to κ's range.  With a single window it falls
back to that window's pairs and says so (``interval_unit``).  ``chance_ci95`` is the 2.5–97.5 percentile band of the
chance rate over the draws (mean over windows per draw): where a random detector's
rate lands.  The p-value is the Monte-Carlo one of the rate against the stricter
chance: ``(1 + #{draws scoring ≥ rate}) / (1 + draws)``.  Between two detectors on
the same windows, :func:`paired_difference` resamples the windows once for both.

Inputs are plain arrays (:class:`ScanView`), so the protocol knows nothing of where
the scans came from: a simulated scene's visibility is computed from its meshes, a
real log's from the scans themselves (:func:`visible_in_scan`).  A table is scored in
parts, each a window's (selections, cells) or the windows' together (which counts
select what ``None`` does, the bootstrap): a cluster runs the former on its workers.

Two paths
---------
The functions here are the reference.  When the optional extension is built
(:data:`KERNEL` ``== "c"``) the neighbour lists, the suppression and a cell's matching
— the detector's pairs and every chance draw's — run compiled
(:mod:`gradedge.experiments.scoring.protocol_fast`, ``_protocol*.c``), and the bootstrap's
arithmetic runs on all resamples at once
(:mod:`gradedge.experiments.scoring.protocol_stats`).  The random numbers are drawn in
numpy on both paths, by the same :class:`numpy.random.Generator` calls in the same
order (:mod:`gradedge.experiments.scoring.protocol_draws` says which: a few calls per
scan and cell, each drawing all of its draws at once; the bootstrap one per row), so
both give the same numbers bit for bit.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field

import numpy as np

from gradedge.experiments.scoring import protocol_fast
from gradedge.experiments.scoring.protocol_draws import rotated_draws, uniform_draws
from gradedge.experiments.scoring.protocol_stats import kappa, paired_difference_windows, window_parts
from gradedge.experiments.scoring.protocol_stats import finite_mean as _mean
from gradedge.experiments.scoring.protocol_stats import pair_rates as _rates
from gradedge.experiments.scoring.protocol_stats import summary as _summary

__all__ = ["ScanView", "EPS_M", "COUNTS", "HEADLINE_EPS_M", "HEADLINE_COUNT", "BOOTSTRAP", "DRAWS",
           "suppress", "select", "match_count", "window_pairs", "score", "ProtocolScore", "paired_difference",
           "paired_difference_windows", "window_parts", "kappa", "KERNEL", "window_selections", "selects_all",
           "table_keys", "window_cells", "table_rows", "compiled_cells", "compiled", "strength_order"]

#: ``"c"`` when the compiled inner loops (:mod:`gradedge.experiments.scoring.protocol_fast`,
#: ``_protocol*.c``) are built and ``GRADEDGE_KERNEL=python`` is not set, else
#: ``"python"``: the functions of this module, the reference, run everything.  Both
#: give the same numbers bit for bit (``tests/unit/experiments/test_protocol_paths.py``);
#: the tests set it to run either path.
KERNEL = "c" if protocol_fast.built() and os.environ.get("GRADEDGE_KERNEL", "auto") != "python" else "python"

#: Matching radii ε (m).
EPS_M = (0.05, 0.1, 0.2, 0.5, 1.0)
#: Features per scan compared (the N strongest after suppression; None: all).
COUNTS = (5, 10, 20, 50, None)
#: The headline cell: ε 0.2 m is about twice the sample spacing at the shipped scenes'
#: median ranges (0.09–0.10 m at 20–23 m, 0.25°), so a feature found again on the
#: neighbouring sample still matches, while 1 m (the paper's footnote 5) lets a
#: random sample along a wall match; 20 a scan is about the density of the built-in
#: detectors' own features (8–31 a scan on paper_outdoor and built_up before suppression).
HEADLINE_EPS_M = 0.2
HEADLINE_COUNT = 20
#: Bootstrap resamples of the windows, and chance draws per window.
BOOTSTRAP = 1000
DRAWS = 200


@dataclass(frozen=True, eq=False)
class ScanView:
    """One scan as the protocol sees it.

    Attributes
    ----------
    points : (n, d) float
        World point of every sample (m); anything where ``candidate`` is False.
    candidate : (n,) bool
        Samples a chance feature may fall on: where the detector's own features may lie
        (:func:`gradedge.experiments.sources.frames.sample_candidates`: every valid
        sample but the free edges).
    visible : (P, n) bool
        ``visible[j, s]``: sample s's place is visible from pose j of the window.
    feature_index : (m,) int
        The detector's features, as sample indices.
    strength : (m,) float
        Their strengths (larger is stronger; NaN is weakest).
    free : (m,) bool
        Features against no return: left out of the headline.
    pose : (3,) float
        The vehicle pose (x m, y m, heading rad), for the separation of pairs.
    """

    points: np.ndarray
    candidate: np.ndarray
    visible: np.ndarray
    feature_index: np.ndarray
    strength: np.ndarray
    free: np.ndarray
    pose: tuple = (0.0, 0.0, 0.0)
    feature_points: np.ndarray | None = None
    _neighbours: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        n = len(self.candidate)
        if self.points.shape[0] != n or self.visible.shape[1] != n:
            raise ValueError(f"points {self.points.shape}, candidate ({n},) and visible {self.visible.shape} "
                             "must describe the same samples")
        m = len(self.feature_index)
        if len(self.strength) != m or len(self.free) != m:
            raise ValueError(f"feature_index ({m},), strength ({len(self.strength)},) and free ({len(self.free)},) "
                             "must have one entry per feature")
        if m and (int(np.min(self.feature_index)) < 0 or int(np.max(self.feature_index)) >= n):
            raise ValueError(f"feature_index must lie in [0, {n})")
        if len(np.unique(self.feature_index)) != m:
            raise ValueError("feature_index must name each sample once (one feature per sample)")
        if self.feature_points is not None and np.shape(self.feature_points) != (m, self.points.shape[1]):
            raise ValueError(f"feature_points must have shape ({m}, {self.points.shape[1]}), "
                             f"got {np.shape(self.feature_points)}")

    def place(self, samples: np.ndarray) -> np.ndarray:
        """(k, d) float: where the features on ``samples`` (sample indices of features) lie."""
        if self.feature_points is None:
            return self.points[samples]
        row = {int(s): r for r, s in enumerate(np.asarray(self.feature_index).tolist())}
        return np.asarray(self.feature_points, dtype=np.float64)[[row[int(s)] for s in samples.tolist()]] \
            if len(samples) else np.zeros((0, self.points.shape[1]))

    def blocked_by(self, eps: float):
        """``(starts, members)``: the samples within ``eps`` of sample s (itself included)
        are ``members[starts[s]:starts[s + 1]]``; computed once per ε.  Only samples with
        a finite point have neighbours."""
        if eps not in self._neighbours:
            points = np.asarray(self.points, dtype=np.float64)
            got = protocol_fast.neighbour_lists(points, eps) if compiled() else None
            self._neighbours[eps] = _neighbour_lists(points, eps) if got is None else got
        return self._neighbours[eps]

    def forget_neighbours(self, eps: float) -> None:
        """Drop the lists :meth:`blocked_by` keeps for ``eps`` (computed again if asked)."""
        self._neighbours.pop(eps, None)

    @property
    def own(self) -> np.ndarray:
        """(k,) int: the sample indices of the features with a return on both sides."""
        return np.asarray(self.feature_index)[~np.asarray(self.free, dtype=bool)]


def compiled() -> bool:
    """Whether the compiled path runs (read at each call: the tests switch :data:`KERNEL`)."""
    return KERNEL == "c" and protocol_fast.built()


def _neighbour_lists(points: np.ndarray, eps: float):
    """CSR neighbour lists within ``eps`` (inclusive) of each point, itself included:
    ``(starts (n + 1,), members)``.  Points are binned on a grid of cell ``eps``, so only
    points in adjacent cells are compared (linear in the points for a scan's spacing)."""
    n, d = points.shape
    finite = np.flatnonzero(np.all(np.isfinite(points), axis=1))
    P = points[finite]
    cells = np.floor(P / eps).astype(np.int64)
    lo = cells.min(axis=0) - 1 if len(P) else np.zeros(d, np.int64)
    span = (cells.max(axis=0) - lo + 2) if len(P) else np.ones(d, np.int64)
    mult = np.cumprod(np.concatenate([[1], span[:-1]]))
    key = (cells - lo) @ mult
    order = np.argsort(key, kind="stable")
    skey = key[order]
    uniq, first, count = np.unique(skey, return_index=True, return_counts=True)
    rows, cols = [], []
    offsets = np.stack(np.meshgrid(*[[-1, 0, 1]] * d, indexing="ij"), axis=-1).reshape(-1, d)
    for off in offsets:
        target = uniq + off @ mult
        pos = np.searchsorted(uniq, target)
        pos_ok = np.minimum(pos, len(uniq) - 1)
        hit = (pos < len(uniq)) & (uniq[pos_ok] == target)
        ca, cb = np.flatnonzero(hit), pos[hit]
        if ca.size == 0:
            continue
        # every point of cell ca against every point of cell cb
        na, nb = count[ca], count[cb]
        reps = na * nb
        ia_cell = np.repeat(np.arange(ca.size), reps)
        within = np.arange(reps.sum()) - np.repeat(np.cumsum(reps) - reps, reps)
        ia = first[ca][ia_cell] + within // nb[ia_cell]
        ib = first[cb][ia_cell] + within % nb[ia_cell]
        i, j = order[ia], order[ib]
        close = np.sum((P[i] - P[j]) ** 2, axis=1) <= eps * eps
        rows.append(i[close])
        cols.append(j[close])
    i = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    j = np.concatenate(cols) if cols else np.zeros(0, np.int64)
    src, dst = finite[i], finite[j]
    srt = np.lexsort((dst, src))
    src, dst = src[srt], dst[srt]
    starts = np.zeros(n + 1, dtype=np.int64)
    np.add.at(starts, src + 1, 1)
    return np.cumsum(starts), dst


def suppress(view: "ScanView", order: np.ndarray, radius: float, limit: int | None = None) -> np.ndarray:
    """Greedy non-maximum suppression: of ``order`` (sample indices, strongest first)
    keep each one farther than ``radius`` from every one kept before it, until ``limit``
    are kept (None: all).  Returns the kept indices, in ``order``'s order."""
    starts, members = view.blocked_by(radius)
    if compiled():
        got = protocol_fast.suppress(order, starts, members, len(view.candidate), limit)
        if got is not None:
            return got
    blocked = np.zeros(len(view.candidate), dtype=bool)
    kept: list[int] = []
    for idx in order.tolist():
        if blocked[idx]:
            continue
        kept.append(idx)
        if limit is not None and len(kept) >= limit:
            break
        blocked[members[starts[idx]:starts[idx + 1]]] = True
    return np.array(kept, dtype=np.int64)


def _scrambled(idx: np.ndarray) -> np.ndarray:
    """A fixed pseudo-random key per sample index (Fibonacci hashing, 64 bits)."""
    with np.errstate(over="ignore"):
        return idx.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)


def strength_order(view: ScanView) -> np.ndarray:
    """The own features' sample indices, strongest first, ties in a fixed pseudo-random
    order of their sample index (by index, a detector firing everywhere with one strength
    kept each scan's first samples: the same bearings from every pose).

    Features without a strength (NaN: a plugin that reports no D, a line end) come
    after every feature with one, in a fixed pseudo-random order of their sample
    index: so the N "strongest" of a detector without strengths are spread along the
    scan, not its first N samples, and the same scan gives the same order."""
    own = ~np.asarray(view.free, dtype=bool)
    idx = np.asarray(view.feature_index, dtype=np.int64)[own]
    s = np.asarray(view.strength, dtype=np.float64)[own]
    none = np.isnan(s)
    # ties in strength in the same pseudo-random order: by sample index they were the scan's
    # first samples, the same bearings from every pose (a detector firing everywhere with one
    # D then matched its own placement and scored near the top)
    strong = idx[~none][np.lexsort((_scrambled(idx[~none]), -s[~none]))]  # lexsort: the last key first
    weak = idx[none][np.argsort(_scrambled(idx[none]), kind="stable")]
    return np.concatenate([strong, weak])


def select(view: ScanView, eps: float, count: int | None) -> np.ndarray:
    """The sample indices of the ``count`` strongest own features after suppression at
    ``eps`` (all of them for None or fewer than ``count``)."""
    return suppress(view, strength_order(view), eps, count)


def match_count(a: np.ndarray, b: np.ndarray, eps: float) -> int:
    """Greedy one-to-one matches within ``eps`` between point sets ``a`` (k, d) and
    ``b`` (l, d): the closest pair first (ties by a's then b's index)."""
    if len(a) == 0 or len(b) == 0:
        return 0
    d2 = np.sum((a[:, None, :] - b[None, :, :]) ** 2, axis=2)
    ia, ib = np.nonzero(d2 <= eps * eps)
    if ia.size == 0:
        return 0
    order = np.lexsort((ib, ia, d2[ia, ib]))
    used_a = np.zeros(len(a), dtype=bool)
    used_b = np.zeros(len(b), dtype=bool)
    n = 0
    for x, y in zip(ia[order].tolist(), ib[order].tolist()):
        if not used_a[x] and not used_b[y]:
            used_a[x] = used_b[y] = True
            n += 1
    return n


def window_pairs(views: list[ScanView], selected: list[np.ndarray], eps: float, placed=None) -> np.ndarray:
    """(pairs, 3) float: for each pair (i < j), the matches, |A| and |B| (module docstring).

    ``selected[i]``: sample indices of scan i's features; ``placed[i]`` (k_i, d) where
    they lie (default: their samples' points)."""
    if placed is None:
        placed = [v.points[s] for v, s in zip(views, selected)]
    out = []
    for i in range(len(views)):
        for j in range(i + 1, len(views)):
            ka = views[i].visible[j, selected[i]]
            kb = views[j].visible[i, selected[j]]
            out.append((match_count(placed[i][ka], placed[j][kb], eps), int(ka.sum()), int(kb.sum())))
    return np.array(out, dtype=np.float64).reshape(-1, 3)


def _uniform_draws(view: ScanView, k: int, eps: float, draws: int, rng: np.random.Generator) -> list:
    """:func:`~gradedge.experiments.scoring.protocol_draws.uniform_draws` on ``view``: its
    candidates in random order, thinned by :func:`suppress` at ``eps`` to ``k``."""
    return uniform_draws(np.flatnonzero(view.candidate), k, draws, rng, lambda order: suppress(view, order, eps, k),
                         view.blocked_by(eps) if k and draws else None)


@dataclass(eq=False)
class WindowCell:
    """One window at one (ε, count): the detector's pairs and the chance rates per draw."""

    pairs: np.ndarray            # (pairs, 3) matches, |A|, |B|
    selected: list               # per scan, the selected sample indices
    uniform: np.ndarray          # (draws,) the window's rate under each uniform draw
    rotated: np.ndarray          # (draws,) under each rotated draw

    @property
    def rate(self) -> float:
        return _mean(_rates(self.pairs))


def score_cell(views: list[ScanView], eps: float, count: int | None, draws: int, rng: np.random.Generator,
               chance: bool = True, selected: list | None = None) -> WindowCell:
    """A window at one (ε, count): the selection, its pairs, and ``draws`` of each chance.

    ``selected``: the selection (:func:`select` of each view), when already known.
    The generator calls, in order: view by view, its uniform draws'
    (:func:`~gradedge.experiments.scoring.protocol_draws.uniform_draws`: the batch,
    then the continuations of its rows that ran out), then its rotated draws' shifts
    (:func:`~gradedge.experiments.scoring.protocol_draws.rotated_draws`).  On the
    compiled path (:data:`KERNEL`) the same calls are made in the same order and the
    rows' suppression and all the matching run compiled
    (:func:`gradedge.experiments.scoring.protocol_fast.cell_pairs`)."""
    if selected is None:
        selected = [select(v, eps, count) for v in views]
    if compiled():
        got = protocol_fast.cell_pairs(views, selected, [v.place(s) for v, s in zip(views, selected)], eps,
                                       draws if chance else 0, rng)
        if got is not None:
            return WindowCell(*got)
    pairs = window_pairs(views, selected, eps, [v.place(s) for v, s in zip(views, selected)])
    n = draws if chance else 0
    uni, rot = [], []  # per view, its draws
    for v, s in zip(views, selected):
        uni.append(_uniform_draws(v, len(s), eps, n, rng))
        rot.append(rotated_draws(v.candidate, s, n, rng))
    uniform = np.array([_mean(_rates(window_pairs(views, [u[d] for u in uni], eps))) for d in range(n)])
    rotated = np.array([_mean(_rates(window_pairs(views, [r[d] for r in rot], eps))) for d in range(n)])
    return WindowCell(pairs, selected, uniform.reshape(n), rotated.reshape(n))


@dataclass(eq=False)
class ProtocolScore:
    """The protocol over a run's windows: ``cells[(eps, count)]`` per window, and the rows."""

    eps: tuple
    counts: tuple
    cells: dict = field(default_factory=dict)   # (eps, count) -> list of WindowCell (one per window)
    rows: list = field(default_factory=list)
    poses: list = field(default_factory=list)   # per window, the poses

    def row(self, eps: float, count: int | None) -> dict:
        for r in self.rows:
            if r["eps_m"] == eps and r["count"] == count:
                return r
        raise KeyError(f"no row at eps {eps} m, count {count}: the table has eps {self.eps} and counts {self.counts}")

    def headline(self) -> dict | None:
        """The headline cell (:data:`HEADLINE_EPS_M`, :data:`HEADLINE_COUNT`); None when
        the table was computed without it."""
        if HEADLINE_EPS_M not in self.eps or HEADLINE_COUNT not in self.counts:
            return None
        r = self.row(HEADLINE_EPS_M, HEADLINE_COUNT)
        return {"eps_m": r["eps_m"], "count": r["count"], **{k: r[k] for k in (
            "rate", "chance", "chance_ci95", "kappa", "kappa_ci95", "p_value", "pairs", "interval_unit")}}


def score(windows: list[list[ScanView]], seed, eps=EPS_M, counts=COUNTS, draws: int = DRAWS,
          bootstrap: int = BOOTSTRAP) -> ProtocolScore:
    """The protocol on ``windows`` (each a list of :class:`ScanView` of one place).

    ``seed``: a list of ints; cell ``(e, c)`` of window ``w`` draws from
    ``default_rng(seed + [w, *cell_key(e, c)])`` and its summary's bootstrap from
    ``default_rng(seed + [10**6, *cell_key(e, c)])``: by the cell's values, not its
    place in the table, so every number is reproducible and a cell's numbers do not
    depend on which other cells the table has (``count or 0``: count 0, which keeps
    one feature a scan, shares ``None``'s seeds).  A count that selects what ``None``
    does (no scan has more features after suppression) is ``None``'s cell, its draws
    and its bootstrap: the same selection is the same experiment.
    """
    if not windows:
        raise ValueError("no windows to score")
    out = ProtocolScore(tuple(eps), tuple(counts), poses=[[v.pose for v in win] for win in windows])
    fast = compiled()
    # the compiled path selects once per cell, from each view's strength order computed once
    orders = [[strength_order(v) for v in win] for win in windows] if fast else None
    pool = protocol_fast.overlap_pool() if fast and len(windows) > 1 else None
    try:
        _score_table(out, windows, seed, draws, bootstrap, fast, orders, pool)
    finally:
        if pool is not None:
            pool.shutdown()
    return out


def cell_key(eps: float, count: int | None) -> list:
    """``[round(eps · 10⁶), count or 0]``: the cell's part of its generators' seeds (ε in µm)."""
    return [int(round(float(eps) * 1e6)), int(count or 0)]


def _score_table(out: "ProtocolScore", windows: list, seed, draws: int, bootstrap: int, fast: bool, orders, pool):
    """The rows of :func:`score` into ``out``, ε by ε, from the table's parts
    (:func:`window_selections`, :func:`table_keys`, :func:`window_cells`,
    :func:`table_rows`: what a cluster runs window by window).  ``fast``: the compiled
    path, with each view's strength ``orders`` and the ``pool`` of :func:`compiled_cells`.

    At each ε, every selection is made first (on the compiled path from the neighbour
    lists of each view's own features alone, :func:`_suppress_among`), which decides
    which counts select what ``None`` does; then the cells: on the compiled path a
    window's cells at ε are drawn together, view by view, each view's full neighbour
    lists (the uniform draws need them) built once and dropped when every cell has drawn
    from them (a dense 3-D sweep's lists at 1 m run to a GB a view).  Each
    cell draws from ``seed + [w] + cell_key(e, key)`` and its bootstrap from
    ``seed + [10**6] + cell_key(e, key)``: the order of the work moves no number."""
    seed = list(seed)
    n = len(windows)
    for e in out.eps:
        chosen = [window_selections(win, e, out.counts, None if orders is None else orders[w])
                  for w, win in enumerate(windows)]
        keys, first = table_keys([selects_all(ch) for ch in chosen], out.counts)
        if fast:
            tasks = [(w, key) for w in range(n) for key in first]
            sel = {k: [ch[c] for ch in chosen] for k, c in first.items()}
            got = compiled_cells(windows, e, draws, seed, tasks, sel, first, pool)
        else:
            got = {(w, key): cell for w, (win, ch) in enumerate(zip(windows, chosen))
                   for key, cell in window_cells(win, w, e, draws, seed, ch, first).items()}
        table_rows(out, e, keys, first, {key: [got[(w, key)] for w in range(n)] for key in first}, seed, bootstrap)


def window_selections(views: list[ScanView], eps: float, counts, orders: list | None = None) -> dict:
    """``{count: [selection of each view]}``: one window's :func:`select` at ``eps`` for
    every count of ``counts`` and for ``None`` (all), the sample indices each view keeps.
    On the compiled path from each view's strength order (``orders``, computed here when
    None) and the neighbour lists of its own features alone (:func:`_suppress_among`);
    on the reference path by :func:`select`, whose full neighbour lists stay cached."""
    wanted = list(dict.fromkeys([*counts, None]))
    if not compiled():
        return {c: [select(v, eps, c) for v in views] for c in wanted}
    orders = [strength_order(v) for v in views] if orders is None else orders
    return {c: [_suppress_among(v, o, eps, c) for v, o in zip(views, orders)] for c in wanted}


def selects_all(chosen: dict) -> dict:
    """``{count: bool}`` of one window's :func:`window_selections`: whether the count
    selects in every view what ``None`` does (no view has more after suppression)."""
    every = chosen[None]
    return {c: c is None or all(np.array_equal(s, a) for s, a in zip(sel, every)) for c, sel in chosen.items()}


def table_keys(same: list, counts) -> tuple[dict, dict]:
    """The cross-window part of a table at one ε: ``(keys, first)`` from every window's
    :func:`selects_all` (``same``, one dict per window).  ``keys[count]`` is the key of
    the count's cells — ``None`` when it selects what ``None`` does in every window (the
    same selection is the same experiment: ``None``'s cells, draws and bootstrap) —
    ``first[key]`` the first count of ``counts`` with that key, the one its cells are
    scored for."""
    keys, first = {}, {}
    for c in counts:
        keys[c] = None if all(s[c] for s in same) else c
        first.setdefault(keys[c], c)
    return keys, first


def window_cells(views: list[ScanView], w: int, eps: float, draws: int, seed: list, chosen: dict,
                 first: dict) -> dict:
    """``{key: WindowCell}``: window ``w``'s cells at ``eps`` (:func:`score_cell`), one per
    key of :func:`table_keys`'s ``first``, each with the selection ``chosen[first[key]]``
    (its :func:`window_selections`) and drawing from ``seed + [w] + cell_key(eps, key)``;
    the views' neighbour lists at ``eps`` are dropped after."""
    out = {key: score_cell(views, eps, c, draws, np.random.default_rng(list(seed) + [w] + cell_key(eps, key)),
                           selected=chosen[c]) for key, c in first.items()}
    for v in views:
        v.forget_neighbours(eps)
    return out


def table_rows(out: "ProtocolScore", eps: float, keys: dict, first: dict, cells: dict, seed: list,
               bootstrap: int) -> None:
    """The rows of ``out`` at ``eps``, one per count in ``out.counts``' order, from every
    window's cells of each key (``cells[key]``, in window order): each key's summary
    over the windows (the bootstrap, from ``seed + [10**6] + cell_key(eps, key)``)."""
    done = {key: _summary(cells[key], np.random.default_rng(list(seed) + [10**6] + cell_key(eps, key)), bootstrap,
                          batched=compiled()) for key in first}
    for c in out.counts:
        _add_row(out, eps, c, cells[keys[c]], done[keys[c]])


def _add_row(out: "ProtocolScore", e: float, c, cells: list, summary: dict) -> None:
    out.cells[(e, c)] = cells
    short = [len(s) for cell in cells for s in cell.selected if c is not None and len(s) < c]
    out.rows.append({"eps_m": e, "count": c, **copy.deepcopy(summary), "scans_below_count": len(short)})


def _suppress_among(view: ScanView, order: np.ndarray, eps: float, limit) -> np.ndarray:
    """:func:`suppress` of ``order`` from the neighbour lists of its own samples alone:
    the same kept samples, as suppression reads whether a sample is blocked only at the
    samples of ``order`` (a sample blocks its neighbours within ``eps`` by the grid's
    rule; among ``order``'s points the lists hold exactly those pairs).  The full lists
    of the view are then not needed to select; a case the extension does not take runs
    :func:`suppress` itself."""
    pts = np.asarray(view.points, dtype=np.float64)[order]
    lists = protocol_fast.neighbour_lists(pts, eps) if len(order) else None
    got = None if lists is None else protocol_fast.suppress(np.arange(len(order), dtype=np.int64), lists[0], lists[1],
                                                            len(order), limit)
    return suppress(view, order, eps, limit) if got is None else order[got]


def compiled_cells(windows, eps: float, draws: int, seed: list, tasks: list, chosen: dict, count: dict,
                   pool) -> dict:
    """:func:`score_cell` of each ``(window, key)`` of ``tasks`` on the compiled path
    (``windows[w]``: window w's views), in that order, through one
    :class:`~gradedge.experiments.scoring.protocol_queue.CellQueue` (``pool``: its
    matching thread, or None): each from its generator ``seed + [w] + cell_key(eps,
    key)`` and its selection ``chosen[key][w]`` (``count[key]``: the count it stands
    for); a window's cells are drawn together, view by view, each view's neighbour lists
    dropped once they have drawn from them.  Returns ``(window, key) -> WindowCell``."""
    from gradedge.experiments.scoring.protocol_queue import CellQueue

    queue = CellQueue(draws, seed, pool)
    keys: dict = {}  # window -> its keys, windows in the order of their first task
    for w, key in tasks:
        keys.setdefault(w, []).append(key)
    for w, ks in keys.items():  # a window's cells drawn together, view by view, each view's lists then dropped
        queue.put_many([(w, k) for k in ks], windows[w], w, eps, ks, [count[k] for k in ks],
                       [chosen[k][w] for k in ks])
        for v in windows[w]:
            v.forget_neighbours(eps)
    return queue.drain()


def paired_difference(a: ProtocolScore, b: ProtocolScore, eps: float = HEADLINE_EPS_M,
                      count: int | None = HEADLINE_COUNT, seed=(0,), bootstrap: int = BOOTSTRAP) -> dict:
    """κ(a) − κ(b) on the same windows, with a 95 % interval
    (:func:`~gradedge.experiments.scoring.protocol_stats.interval`) and a
    two-sided p-value, both from one bootstrap of the windows shared by both (each with
    its own stricter chance): ``bootstrap`` resamples from ``default_rng(seed)``, drawn at
    once (:func:`~gradedge.experiments.scoring.protocol_stats.resamples`); the p-value
    is the interval's t test (:func:`~gradedge.experiments.scoring.protocol_stats.two_sided_p`),
    so p < 0.05 exactly where the interval excludes 0."""
    ca, cb = a.cells[(eps, count)], b.cells[(eps, count)]
    if len(ca) != len(cb):
        raise ValueError(f"the two scores have {len(ca)} and {len(cb)} windows: not the same scans")
    return paired_difference_windows(window_parts(ca), window_parts(cb), seed, bootstrap)
