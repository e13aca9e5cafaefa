"""The protocol's cells on the compiled path, one's matching running while the next one's draws are made.

A cell (:func:`gradedge.experiments.scoring.protocol.score_cell`) is its chance draws,
made in Python by the reference's generator calls
(:func:`~gradedge.experiments.scoring.protocol_fast.prepare_cells`), then their matching,
compiled, without the GIL (:class:`~gradedge.experiments.scoring.protocol_fast.PendingCell`).
:class:`CellQueue` runs each matching in one other thread (the pool of
:func:`~gradedge.experiments.scoring.protocol_fast.overlap_pool`) while the next cell's
draws are made here, so that the two overlap on two cores, whichever window the next
cell is of: :func:`gradedge.experiments.scoring.protocol.score` puts a whole ε's cells
through one queue, :class:`~gradedge.experiments.scoring.protocol_stream.TableStream`
every cell of the run as its windows come.  The draws stay in this thread, in the order
the cells are put, each from its own generator: the numbers do not depend on the thread.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CellQueue"]


class CellQueue:
    """Cells scored in the order they are put (:meth:`put_many`), the draws of at most two
    puts held at once.

    ``draws``: chance draws of each kind per cell; ``seed``: the table's (cell ``(eps,
    key)`` of window ``w`` draws from ``seed + [w] + cell_key(eps, key)``); ``pool``: the
    thread the matching runs in, or None to run it here.  A cell is in :attr:`done` (its
    task -> :class:`~gradedge.experiments.scoring.protocol.WindowCell`) once a later put is
    made (the cells of the last put may still be running), or after :meth:`drain`.
    """

    def __init__(self, draws: int, seed, pool=None):
        self.draws, self.seed, self.pool = draws, list(seed), pool
        self.done: dict = {}
        self._running: list = []  # (task, pending cell, its future or None)

    def put_many(self, tasks: list, views: list, w: int, eps: float, keys: list, counts: list, selections: list,
                 forget: bool = True) -> None:
        """Window ``w``'s cells (its ``views``) at ``eps`` for several keys at once: cell
        ``(eps, keys[c])`` with the selection ``selections[c]`` (``counts[c]``: the count it
        stands for, which the reference is given where the extension does not take the
        window) into :attr:`done` as ``tasks[c]``, their draws made before this returns,
        view by view (:func:`~gradedge.experiments.scoring.protocol_fast.prepare_cells`),
        each view's neighbour lists at ``eps`` dropped once drawn from (``forget``).
        Their matchings run one after the other while the next cells' draws are made."""
        from gradedge.experiments.scoring import protocol, protocol_fast

        rngs = [np.random.default_rng(self.seed + [w] + protocol.cell_key(eps, k)) for k in keys]
        placed = [[v.place(s) for v, s in zip(views, sel)] for sel in selections]
        pending = protocol_fast.prepare_cells(views, selections, placed, eps, self.draws, rngs, forget=forget)
        if pending is None:  # a window the extension does not take: nothing drawn yet, the reference runs
            for task, count, sel, rng in zip(tasks, counts, selections, rngs):
                self.done[task] = protocol.score_cell(views, eps, count, self.draws, rng, selected=sel)
            return
        for task, cell in zip(tasks, pending):
            if self.pool is None:
                cell.run()
            self._running.append((task, cell, None if self.pool is None else self.pool.submit(cell.run)))
        while len(self._running) > (len(pending) if self.pool is not None else 0):
            self._finish()

    def drain(self) -> dict:
        """Wait for every cell put; returns :attr:`done`."""
        while self._running:
            self._finish()
        return self.done

    def _finish(self) -> None:
        from gradedge.experiments.scoring.protocol import WindowCell

        task, pending, future = self._running.pop(0)
        if future is not None:
            future.result()  # the matching's exception, if any, raised here
        self.done[task] = WindowCell(*pending.result())
