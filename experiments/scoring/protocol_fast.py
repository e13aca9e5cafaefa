"""The protocol's compiled path: the optional extension and what it is given.

:mod:`gradedge.experiments.scoring._protocol` (``setup.py``; an exact port of the
reference functions of :mod:`gradedge.experiments.scoring.protocol`, see
``_protocol.h``) is imported here if it was built.  :func:`neighbour_lists` and
:func:`suppress` run one scan's neighbour lists and suppression on it;
:func:`uniform_draws` the suppression of one scan's uniform draws; :func:`cell_pairs`
one window at one (ε, count): the detector's pairs and every chance draw's.  The
random numbers are drawn here, in Python, by the reference's
:class:`numpy.random.Generator` calls in the reference's order
(:mod:`gradedge.experiments.scoring.protocol_draws`); the extension only consumes them
(of the uniform draws' rows it says how many candidates each that ran out leaves open:
the size of the one further call that continues them).  Each returns ``None`` where
its input is one the extension does not take (a dtype or a dimension the reference
would treat otherwise), so that the protocol runs its Python path instead.
:func:`prepare_cell` and :class:`PendingCell` split :func:`cell_pairs` in two, so that
a window's matching (which releases the GIL) may run in the thread of
:func:`overlap_pool` while the next window's draws are made.
"""

from __future__ import annotations

import numpy as np

from gradedge.experiments.scoring.protocol_draws import batch_width, shuffle_bounds

try:  # the optional compiled loops (setup.py; exact port of the Python ones)
    from gradedge.experiments.scoring import _protocol

    #: Why :mod:`gradedge.experiments.scoring._protocol` is not used, or ``None`` when it is importable.
    PROTOCOL_UNAVAILABLE: str | None = None
except ImportError as exc:  # not built (no C compiler at install): the Python path
    _protocol = None
    PROTOCOL_UNAVAILABLE = str(exc) or "not built"

__all__ = ["PROTOCOL_UNAVAILABLE", "built", "neighbour_lists", "suppress", "uniform_draws", "cell_pairs",
           "prepare_cell", "prepare_cells", "PendingCell", "overlap_pool"]

#: Coordinates the compiled squared distance sums one after the other, as numpy sums
#: fewer than 8 (pairwise beyond); the neighbour lists' grid takes at most 3.
MAX_DIM = 7
MAX_GRID_DIM = 3


def built() -> bool:
    """Whether the compiled extension is importable (read at each call: the tests swap it)."""
    return _protocol is not None


def neighbour_lists(points: np.ndarray, eps: float):
    """:func:`gradedge.experiments.scoring.protocol._neighbour_lists` compiled: ``(starts
    (n + 1,) int64, members)``, the same arrays; ``None`` to run the Python path.

    ``points``: (n, d) float64."""
    eps = float(eps)
    if points.ndim != 2 or not 1 <= points.shape[1] <= MAX_GRID_DIM or not (0.0 < eps < np.inf):
        return None
    got = _protocol.neighbours(np.ascontiguousarray(points, dtype=np.float64).reshape(-1), points.shape[1], eps)
    if got is None:  # a cell index past int64
        return None
    return np.frombuffer(got[0], dtype=np.int64), np.frombuffer(got[1], dtype=np.int64)


def suppress(order: np.ndarray, starts: np.ndarray, members: np.ndarray, n: int, limit) -> np.ndarray | None:
    """:func:`gradedge.experiments.scoring.protocol.suppress` compiled, on the neighbour
    lists ``(starts, members)`` of ``n`` samples: the kept indices (int64), or ``None``
    to run the Python path (an ``order`` of other than sample indices in range, a
    ``limit`` other than None or an integer)."""
    order = np.asarray(order)
    if order.ndim != 1 or order.dtype.kind not in "iu" or not (limit is None or isinstance(limit, (int, np.integer))):
        return None
    order = np.ascontiguousarray(order, dtype=np.int64)
    if order.size and (int(order.min()) < 0 or int(order.max()) >= n):
        return None  # the reference's own indexing decides (a negative index, an IndexError)
    # the reference stops once len(kept) >= limit, after its first for any limit <= 0
    lim = -1 if limit is None else max(int(limit), 0)
    out = np.empty(order.size, dtype=np.int64)
    k = _protocol.suppress(order, np.ascontiguousarray(starts, dtype=np.int64),
                           np.ascontiguousarray(members, dtype=np.int64), int(n), lim, out)
    return out[:k]


def _window_ok(views, placed) -> bool:
    """Whether the window is one the extension computes as the reference does: float64
    points of one dimension (1..7), bool candidates and visibility with a row per pose."""
    if not views:
        return False
    dim = views[0].points.shape[1] if views[0].points.ndim == 2 else 0
    if not 1 <= dim <= MAX_DIM:
        return False
    for v, p in zip(views, placed):
        if (v.points.dtype != np.float64 or v.points.ndim != 2 or v.points.shape[1] != dim
                or np.asarray(v.candidate).dtype != bool or np.asarray(v.visible).dtype != bool
                or v.visible.ndim != 2 or v.visible.shape[0] < len(views) or np.shape(p)[1:] != (dim,)):
            return False
    return True


class PendingCell:
    """One window's cell with its draws made: :meth:`run` the compiled matching (the GIL
    released: another thread may make the next window's draws meanwhile), then
    :meth:`result`."""

    def __init__(self, args: tuple, selected: list, draws: int, n_pairs: int, own, uni, rot):
        self._args, self._selected, self._draws, self._n_pairs = args, selected, draws, n_pairs
        self._own, self._uni, self._rot = own, uni, rot

    def run(self) -> None:
        """The extension's pass over the selection and every draw (fills the pairs)."""
        _protocol.cell(*self._args)
        self._args = None  # the draws: free them as soon as they are matched

    def result(self) -> tuple:
        """``(pairs, selected, uniform, rotated)``, after :meth:`run`."""
        from gradedge.experiments.scoring.protocol_stats import finite_row_means, pair_rates

        def chance(pairs):  # per draw, finite_mean(pair_rates(pairs of the draw))
            return finite_row_means(pair_rates(pairs.reshape(-1, 3)).reshape(self._draws, self._n_pairs))

        return self._own, list(self._selected), chance(self._uni), chance(self._rot)


def uniform_draws(cand: np.ndarray, k: int, lists: tuple, n: int, draws: int, rng: np.random.Generator):
    """:func:`gradedge.experiments.scoring.protocol_draws.uniform_draws` of one view, compiled:
    ``(kept (draws, k) int64, count (draws,) int64)``, draw d's features
    ``kept[d, :count[d]]``.

    ``cand``: the view's candidates (c int64 sample indices, ascending, c >= 1);
    ``lists``: its neighbour lists ``(starts, members)`` at ε, of ``n`` samples;
    ``k`` >= 1, ``draws`` >= 1.  The reference's generator calls in its order: the
    batch ``rng.integers(0, c, size=(draws, batch_width(k)))``, whose rows the
    extension reads and suppresses, saying how many candidates each row that ran out
    leaves open (``opened``); then, if any, the continuations' one
    ``rng.integers(0, shuffle_bounds(opened))``, with which the extension shuffles
    those rows' open candidates and goes on through them."""
    starts, members = (np.ascontiguousarray(a, dtype=np.int64) for a in lists)
    cand = np.ascontiguousarray(cand, dtype=np.int64)
    batch = rng.integers(0, cand.size, size=(draws, batch_width(k)))
    kept = np.empty((draws, k), dtype=np.int64)
    count = np.empty(draws, dtype=np.int64)
    opened = np.empty(draws, dtype=np.int64)
    _protocol.uniform(cand, batch, starts, members, int(n), int(k), kept, count, opened)
    if opened.any():
        bounds = shuffle_bounds(opened[opened > 0])
        picks = rng.integers(0, bounds) if bounds.size else np.zeros(0, dtype=np.int64)
        _protocol.uniform_more(cand, batch, starts, members, int(n), int(k), kept, count, opened, picks)
    return kept, count


def prepare_cell(views: list, selected: list, placed: list, eps: float, draws: int,
                 rng: np.random.Generator) -> PendingCell | None:
    """The draws of :func:`cell_pairs`, made (the uniform ones' rows suppressed), and its
    input packed; ``None`` (nothing drawn) to run the Python path."""
    got = prepare_cells(views, [selected], [placed], eps, draws, [rng], forget=False)
    return None if got is None else got[0]


def prepare_cells(views: list, selections: list, placed: list, eps: float, draws: int, rngs: list,
                  forget: bool = True) -> list | None:
    """:func:`prepare_cell` of one window at one ε for several selections at once
    (``selections[c]``, ``placed[c]``, each drawing from its own generator ``rngs[c]``),
    view by view: each cell's calls on its own generator are those :func:`prepare_cell`
    makes, in its order, so the numbers are the same; but only one view's neighbour
    lists at ``eps`` are needed at a time, and with ``forget`` each is dropped once every
    cell has drawn from it (a dense 3-D sweep's lists at 1 m run to a GB a view).
    Returns one :class:`PendingCell` per selection, or ``None`` (nothing drawn, nothing
    dropped) to run the Python path for all of them."""
    eps = float(eps)
    if not (0.0 < eps < np.inf) or not all(_window_ok(views, p) for p in placed):
        return None
    P, dim = len(views), views[0].points.shape[1]
    ns = [len(v.candidate) for v in views]
    cells = []  # per selection: (sel, sel_off, uni_sel, uni_count, shifts)
    for selected in selections:
        sel = [np.asarray(s, dtype=np.int64) for s in selected]
        sel_off = np.cumsum([0] + [len(s) for s in sel]).astype(np.int64)
        # uni_sel: draw d, view v from sel_off[v]; shifts 0: none drawn, the selection kept as it is
        cells.append((sel, sel_off, np.zeros((draws, int(sel_off[-1])), dtype=np.int64),
                      np.zeros((draws, P), dtype=np.int64), np.zeros((draws, P), dtype=np.int64)))
    # the reference's random calls of each cell, in its order (score_cell): view by view, the
    # uniform draws (batch, continuations), then the rotated draws' shifts
    for v, view in enumerate(views):
        cand = np.flatnonzero(view.candidate)
        for (sel, sel_off, uni_sel, uni_count, shifts), rng in zip(cells, rngs):
            k = len(sel[v])
            if k == 0 or draws == 0:
                continue
            if cand.size:
                kept, count = uniform_draws(cand, k, view.blocked_by(eps), ns[v], draws, rng)
                uni_sel[:, sel_off[v]:sel_off[v + 1]], uni_count[:, v] = kept, count
            if ns[v] >= 2:
                shifts[:, v] = rng.integers(1, ns[v], size=draws)
        if forget:
            view.forget_neighbours(eps)
    n_pairs = P * (P - 1) // 2
    window = (np.ascontiguousarray(np.concatenate([v.points for v in views]).reshape(-1)),
              np.cumsum([0] + ns).astype(np.int64),
              np.concatenate([np.ascontiguousarray(v.visible[:P]).reshape(-1) for v in views]).view(np.uint8),
              np.concatenate([np.asarray(v.candidate) for v in views]).view(np.uint8))
    out = []
    for (sel, sel_off, uni_sel, uni_count, shifts), selected, where in zip(cells, selections, placed):
        own = np.empty((n_pairs, 3))
        uni = np.empty((draws, n_pairs, 3))
        rot = np.empty((draws, n_pairs, 3))
        args = (dim, eps, *window, np.concatenate(sel), sel_off,
                np.ascontiguousarray(np.concatenate([np.asarray(p, dtype=np.float64).reshape(-1, dim) for p in where])
                                     .reshape(-1)),
                draws, uni_sel.reshape(-1), uni_count.reshape(-1), shifts.reshape(-1),
                own.reshape(-1), uni.reshape(-1), rot.reshape(-1))
        out.append(PendingCell(args, selected, draws, n_pairs, own, uni, rot))
    return out


def cell_pairs(views: list, selected: list, placed: list, eps: float, draws: int, rng: np.random.Generator):
    """The pairs and chance rates of :func:`gradedge.experiments.scoring.protocol.score_cell`.

    ``selected[i]``: view i's selection (int64 sample indices, strongest first);
    ``placed[i]`` (k_i, d) where its features lie; ``draws`` chance draws of each kind
    from ``rng``.  Returns ``(pairs, selected, uniform, rotated)``, the fields of a
    :class:`~gradedge.experiments.scoring.protocol.WindowCell` and its values, or
    ``None`` to run the Python path (:func:`prepare_cell`, :class:`PendingCell`).

    The draws are the reference's (``score_cell``): view by view, for one with a
    selection (k features) and candidates, :func:`uniform_draws` (its batch, then its
    continuations), then for one with a selection and n >= 2 samples one
    ``rng.integers(1, n, size=draws)`` (the rotated draws' shifts).  The extension
    gets, for the P views concatenated: the points ``pts`` (N, d), ``off`` (P + 1)
    where each view's samples begin, ``vis`` each view's (P, n_v) visibility, ``cand``
    the candidates, the selections ``sel`` with ``sel_off`` and their places
    ``placed``, and the draws: ``uni_sel`` (draws, sel_off[P]), draw d's uniform
    features of view v at ``sel_off[v]``, ``uni_count`` (draws, P) how many, and
    ``shifts`` (draws, P; 0 where none was drawn: the selection is kept as it is).  It
    writes the (pairs, 3) matches, |A|, |B| of the selection to ``own`` and of each
    draw to ``uni`` and ``rot`` (draws, pairs, 3).
    """
    pending = prepare_cell(views, selected, placed, eps, draws, rng)
    if pending is None:
        return None
    pending.run()
    return pending.result()


def overlap_pool():
    """A thread to run one window's compiled matching in while the next window's draws are
    made (:func:`gradedge.experiments.scoring.protocol.score`), or ``None`` for one thread
    only: ``GRADEDGE_THREADS=1`` or a single usable CPU (the association's
    :func:`~gradedge.experiments.scoring.assoc_dispatch.batch_threads` decides).  The
    numbers do not depend on it: each window draws from its own generator, in order."""
    from concurrent.futures import ThreadPoolExecutor

    from gradedge.experiments.scoring.assoc_dispatch import batch_threads

    return ThreadPoolExecutor(max_workers=1, thread_name_prefix="gradedge-protocol") if batch_threads() >= 2 else None
