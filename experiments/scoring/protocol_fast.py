"""The protocol's compiled path: the optional extension and what it is given.

:mod:`gradedge.experiments.scoring._protocol` (``setup.py``; an exact port of the
reference functions of :mod:`gradedge.experiments.scoring.protocol`, see
``_protocol.c``) is imported here if it was built.  :func:`neighbour_lists` and
:func:`suppress` run one scan's neighbour lists and suppression on it;
:func:`cell_pairs` one window at one (ε, count): the detector's pairs and every chance
draw's.  The random numbers are drawn here, in Python, by the reference's
:class:`numpy.random.Generator` calls in the reference's order; the extension only
consumes them.  Each returns ``None`` where its input is one the extension does not
take (a dtype or a dimension the reference would treat otherwise), so that the
protocol runs its Python path instead.  :func:`prepare_cell` and :class:`PendingCell`
split :func:`cell_pairs` in two, so that a window's matching (which releases the GIL)
may run in the thread of :func:`overlap_pool` while the next window's draws are made.
"""

from __future__ import annotations

import numpy as np

try:  # the optional compiled loops (setup.py; exact port of the Python ones)
    from gradedge.experiments.scoring import _protocol

    #: Why :mod:`gradedge.experiments.scoring._protocol` is not used, or ``None`` when it is importable.
    PROTOCOL_UNAVAILABLE: str | None = None
except ImportError as exc:  # not built (no C compiler at install): the Python path
    _protocol = None
    PROTOCOL_UNAVAILABLE = str(exc) or "not built"

__all__ = ["PROTOCOL_UNAVAILABLE", "built", "neighbour_lists", "suppress", "cell_pairs", "prepare_cell",
           "PendingCell", "overlap_pool"]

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
        self._args = None  # the draws' orders: free them as soon as they are matched

    def result(self) -> tuple:
        """``(pairs, selected, uniform, rotated)``, after :meth:`run`."""
        from gradedge.experiments.scoring.protocol_stats import finite_row_means, pair_rates

        def chance(pairs):  # per draw, finite_mean(pair_rates(pairs of the draw))
            return finite_row_means(pair_rates(pairs.reshape(-1, 3)).reshape(self._draws, self._n_pairs))

        return self._own, list(self._selected), chance(self._uni), chance(self._rot)


def prepare_cell(views: list, selected: list, placed: list, eps: float, draws: int,
                 rng: np.random.Generator) -> PendingCell | None:
    """The draws of :func:`cell_pairs`, made, and its input packed; ``None`` (nothing drawn)
    to run the Python path."""
    eps = float(eps)
    if not (0.0 < eps < np.inf) or not _window_ok(views, placed):
        return None
    P, dim = len(views), views[0].points.shape[1]
    ns = [len(v.candidate) for v in views]
    cands = [np.flatnonzero(v.candidate) for v in views]
    lists = [v.blocked_by(eps) for v in views]
    # the reference's random calls, in its order (score_cell, _uniform_draw, _rotated_draw)
    uni_views = [cands[i] for i in range(P) if len(selected[i]) and cands[i].size]
    rot_views = [i for i in range(P) if len(selected[i]) and ns[i] >= 2]
    rot_n = [ns[i] for i in rot_views]
    permutation, integers = rng.permutation, rng.integers
    perms, shifts_drawn = [], []
    for _ in range(draws):
        for cand in uni_views:
            perms.append(permutation(cand))
        shifts_drawn.append([integers(1, n) for n in rot_n])
    shifts = np.zeros((draws, P), dtype=np.int64)
    if rot_views and draws:
        shifts[:, rot_views] = np.array(shifts_drawn, dtype=np.int64)
    member_off = np.cumsum([0] + [len(m) for _, m in lists])
    n_pairs = P * (P - 1) // 2
    own = np.empty((n_pairs, 3))
    uni = np.empty((draws, n_pairs, 3))
    rot = np.empty((draws, n_pairs, 3))
    sel = [np.asarray(s, dtype=np.int64) for s in selected]
    args = (dim, eps,
            np.ascontiguousarray(np.concatenate([v.points for v in views]).reshape(-1)),
            np.cumsum([0] + ns).astype(np.int64),
            np.concatenate([np.ascontiguousarray(v.visible[:P]).reshape(-1) for v in views]).view(np.uint8),
            np.concatenate([np.asarray(v.candidate) for v in views]).view(np.uint8),
            np.concatenate([np.asarray(st, dtype=np.int64) + off for (st, _), off in zip(lists, member_off)]),
            np.concatenate([np.asarray(m, dtype=np.int64) for _, m in lists]),
            np.concatenate(sel), np.cumsum([0] + [len(s) for s in sel]).astype(np.int64),
            np.ascontiguousarray(np.concatenate([np.asarray(p, dtype=np.float64).reshape(-1, dim) for p in placed])
                                 .reshape(-1)),
            draws,
            np.concatenate(perms) if perms else np.zeros(0, dtype=np.int64),
            shifts.reshape(-1), own.reshape(-1), uni.reshape(-1), rot.reshape(-1))
    return PendingCell(args, selected, draws, n_pairs, own, uni, rot)


def cell_pairs(views: list, selected: list, placed: list, eps: float, draws: int, rng: np.random.Generator):
    """The pairs and chance rates of :func:`gradedge.experiments.scoring.protocol.score_cell`.

    ``selected[i]``: view i's selection (int64 sample indices, strongest first);
    ``placed[i]`` (k_i, d) where its features lie; ``draws`` chance draws of each kind
    from ``rng``.  Returns ``(pairs, selected, uniform, rotated)``, the fields of a
    :class:`~gradedge.experiments.scoring.protocol.WindowCell` and its values, or
    ``None`` to run the Python path (:func:`prepare_cell`, :class:`PendingCell`).

    The draws are the reference's: per draw, for each view (in order) with a selection
    and candidates, ``rng.permutation`` of its candidates (the uniform draw's order),
    then for each with a selection and at least 2 samples ``rng.integers(1, n)`` (the
    rotated draw's shift).  The extension gets, for the P views concatenated: the
    points ``pts`` (N, d), ``off`` (P + 1) where each view's samples begin, ``vis``
    each view's (P, n_v) visibility, ``cand`` the candidates, the neighbour lists at
    ``eps`` (``starts``: each view's n_v + 1 positions into the concatenated
    ``members``, which hold sample indices of their view), the selections ``sel`` with
    ``sel_off`` and their places ``placed``, and the draws: ``perms`` (per draw the
    permutations in that order) and ``shifts`` (draws, P; 0 where none was drawn: the
    selection is kept as it is).  It writes the (pairs, 3) matches, |A|, |B| of the
    selection to ``own`` and of each draw to ``uni`` and ``rot`` (draws, pairs, 3).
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
