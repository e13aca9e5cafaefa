"""The protocol's table scored window by window, so that a run holds one window's views at a time.

:func:`gradedge.experiments.scoring.protocol.score` takes every window's views at once:
at each ε it first makes every window's selections, decides from all of them which
counts select what ``None`` does in every window (those share ``None``'s cells:
:func:`~gradedge.experiments.scoring.protocol.table_keys`), and only then scores the
cells it needs.  A run that keeps every window's views until the end holds every
scan's points and visibility at once — for a multi-beam scene with many poses or
realisations, gigabytes.  :class:`TableStream` scores each window as it comes
(:meth:`TableStream.add`) and keeps only its cells (per draw, a rate of each chance:
kilobytes), so the views can go with the window.

The same numbers
----------------
Which counts share ``None``'s cells is known only once every window is in, so a window
is scored here at ``None`` and at each count already known to have cells of its own
(one that selected other than ``None`` does in an earlier window), each cell from the
generator :func:`~gradedge.experiments.scoring.protocol.score` gives it (``seed + [w] +
cell_key(ε, key)``) and with the selection ``score`` gives it.  A count that has so far
selected what ``None`` does everywhere is undecided: the window is held (its views and
selections, up to :data:`HOLD_BYTES` of them) and its cell at that count made if a
later window decides the count has cells of its own, dropped if none does.
:meth:`TableStream.finish` then takes the table's keys and summaries as ``score``
does.  Each cell draws from its own generator, so the order cells are made in moves no
number: the table is ``score``'s, float for float
(``tests/unit/experiments/test_protocol_stream.py``).  Past the budget the oldest held
window is scored at every undecided count at once, and those of its cells the table
does not keep are work for nothing: a bound on memory, not on the numbers.
"""

from __future__ import annotations

import numpy as np

from gradedge.experiments.scoring import protocol
from gradedge.experiments.scoring.protocol_queue import CellQueue

__all__ = ["TableStream", "HOLD_BYTES"]

#: The most bytes of views (points, visibility, candidates, features) a stream holds for
#: cells it cannot decide yet: a count that has selected what ``None`` does in every
#: window so far may still need cells of its own (a later window has more features), so
#: the windows since are held until it is decided, up to this; past it the oldest is
#: scored at once, cells that may turn out unneeded included.  A log's window is tens of
#: kB (the shared log's whole run fits), a multi-beam sweep's several MB.
HOLD_BYTES = 64 << 20


class TableStream:
    """:func:`gradedge.experiments.scoring.protocol.score`, one window at a time.

    Parameters
    ----------
    seed : list of int
        As :func:`~gradedge.experiments.scoring.protocol.score`'s.
    eps, counts, draws, bootstrap
        The table's radii (m), counts (None: all), chance draws per window and cell and
        bootstrap resamples, as for ``score``.

    :meth:`add` each window's views (a list of
    :class:`~gradedge.experiments.scoring.protocol.ScanView`, in the windows' order),
    then :meth:`finish` for the :class:`~gradedge.experiments.scoring.protocol.ProtocolScore`.
    On the compiled path a thread runs one cell's matching while the next cell's draws
    are made (:func:`~gradedge.experiments.scoring.protocol_fast.overlap_pool`), as in
    ``score``; :meth:`close` (or :meth:`finish`) ends it.
    """

    def __init__(self, seed, eps=protocol.EPS_M, counts=protocol.COUNTS, draws: int = protocol.DRAWS,
                 bootstrap: int = protocol.BOOTSTRAP):
        from gradedge.experiments.scoring import protocol_fast

        self.seed, self.eps, self.counts = list(seed), tuple(eps), tuple(counts)
        self.draws, self.bootstrap = draws, bootstrap
        self.keys = list(dict.fromkeys([*self.counts, None]))  # the keys a cell may have: every count, and None
        self.poses: list = []
        self.same = {e: [] for e in self.eps}
        self._pool = protocol_fast.overlap_pool() if protocol.compiled() else None
        # its done: (eps, key, window) -> WindowCell, on either path; on the compiled one the
        # queue runs the whole run's matchings, so a window's first draws overlap the last's
        self._queue = CellQueue(draws, self.seed, self._pool)
        # the counts known to have cells of their own at each ε (they select other than None
        # does in some window), and the windows held for the others: w -> (views, chosen at
        # each ε, the counts whose cells are still undecided there)
        self._needed = {e: set() for e in self.eps}
        self._held: dict = {}
        self._held_bytes = 0

    def add(self, views: list) -> None:
        """Score the next window: its cells at ``None`` and at every count known to need its
        own; its views held while a count's cells there are undecided (module docstring),
        their neighbour lists dropped."""
        w = len(self.poses)
        self.poses.append([v.pose for v in views])
        pending, chosen_at = {}, {}
        # each view's strength order, once for every ε (the compiled path's selections take it)
        orders = [protocol.strength_order(v) for v in views] if protocol.compiled() else None
        for e in self.eps:
            chosen = protocol.window_selections(views, e, self.counts, orders)
            same = protocol.selects_all(chosen)
            self.same[e].append(same)
            todo = [None]
            for c in self.keys:
                if c is None:
                    continue
                if not same[c] and c not in self._needed[e]:  # c has cells of its own: the held windows' too
                    self._needed[e].add(c)
                    self._release(e, c)
                if c in self._needed[e]:
                    todo.append(c)
                else:
                    pending.setdefault(e, []).append(c)
            self._put(w, views, e, chosen, todo)
            if e in pending:
                chosen_at[e] = chosen
        if pending:
            self._held[w] = (views, chosen_at, pending)
            self._held_bytes += _nbytes(views)
            while self._held_bytes > HOLD_BYTES:
                self._score_held(next(iter(self._held)))

    def _put(self, w: int, views: list, e: float, chosen: dict, keys: list) -> None:
        """Window ``w``'s cells at ``e`` for ``keys`` into the queue; its lists at ``e`` dropped after."""
        if protocol.compiled():  # each view's lists at e dropped once every cell has drawn from them
            self._queue.put_many([(e, k, w) for k in keys], views, w, e, keys, keys, [chosen[k] for k in keys])
            for v in views:  # where the reference ran instead
                v.forget_neighbours(e)
        else:
            got = protocol.window_cells(views, w, e, self.draws, self.seed, chosen, {k: k for k in keys})
            self._queue.done.update({(e, k, w): cell for k, cell in got.items()})

    def _release(self, e: float, c) -> None:
        """Count ``c`` at ``e`` turned out to have cells of its own: score them in the held windows."""
        for w in list(self._held):
            views, chosen_at, pending = self._held[w]
            if c in pending.get(e, ()):
                self._put(w, views, e, chosen_at[e], [c])
                pending[e].remove(c)
                if not pending[e]:
                    del pending[e], chosen_at[e]
            if not pending:
                self._drop_held(w)

    def _score_held(self, w: int) -> None:
        """Window ``w``'s held cells scored now (some may turn out unneeded), its views let go."""
        views, chosen_at, pending = self._held[w]
        for e, counts in pending.items():
            self._put(w, views, e, chosen_at[e], counts)
        self._drop_held(w)

    def _drop_held(self, w: int) -> None:
        views, _, _ = self._held.pop(w)
        self._held_bytes -= _nbytes(views)

    def finish(self) -> protocol.ProtocolScore:
        """The table of every window added (``score``'s numbers); ends the thread."""
        self._held.clear()  # the counts still undecided select what None does everywhere: None's cells
        self._held_bytes = 0
        try:
            done = self._queue.drain()
        finally:
            self.close()
        if not self.poses:
            raise ValueError("no windows to score")
        out = protocol.ProtocolScore(self.eps, self.counts, poses=list(self.poses))
        n = len(self.poses)
        for e in self.eps:
            keys, first = protocol.table_keys(self.same[e], self.counts)
            cells = {key: [done[(e, key, w)] for w in range(n)] for key in first}
            protocol.table_rows(out, e, keys, first, cells, self.seed, self.bootstrap)
        return out

    def close(self) -> None:
        """End the matching thread (idempotent); a later :meth:`add` runs its matching here."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = self._queue.pool = None


def _nbytes(views: list) -> int:
    """The bytes of ``views``' arrays (their neighbour lists are dropped once their draws are made)."""
    return sum(a.nbytes for v in views for a in (v.points, v.candidate, v.visible, v.feature_index, v.strength, v.free)
               if isinstance(a, np.ndarray))

