"""The protocol's chance draws (:mod:`gradedge.experiments.scoring.protocol`, step 4), the
reference: how each scan's random features are drawn, and from which generator calls.

One window at one (ε, count) draws from one :class:`numpy.random.Generator`
(:func:`gradedge.experiments.scoring.protocol.score` seeds it), view by view (the
window's scans in order): that view's :func:`uniform_draws` (its batch, then, if any of
its rows ran out, the one call of their continuations), then its
:func:`rotated_draws` (one call).  Both paths make these calls in this order — the
reference here, the compiled one in
:func:`gradedge.experiments.scoring.protocol_fast.uniform_draws` and
:func:`~gradedge.experiments.scoring.protocol_fast.prepare_cell` — so both give the same
numbers bit for bit.
"""

from __future__ import annotations

import numpy as np

__all__ = ["batch_width", "first_seen", "free_candidates", "shuffle_bounds", "uniform_draws", "rotated_draws"]


def batch_width(k: int) -> int:
    """The length m of a uniform draw's rows for ``k`` features a draw: ``4 k + 32``, at
    most 4,096.  Generous: on the shipped scenes a row almost never runs out before k
    are kept (on fr079's 350-candidate scans a few per cent do, at the larger ε, where
    k features barely fit); one that does is continued exactly (:func:`uniform_draws`)."""
    return min(4 * k + 32, 4096)


def first_seen(row: np.ndarray) -> np.ndarray:
    """``row`` (m,) int with its repeats dropped: each value once, at its first place, in row order."""
    _, first = np.unique(row, return_index=True)
    return row[np.sort(first)]


def free_candidates(cand: np.ndarray, seen: np.ndarray, kept: np.ndarray, lists: tuple) -> np.ndarray:
    """The candidates a uniform row that ran out leaves open (sample indices, ascending):
    of ``cand`` those the row never named (``seen``: its positions into ``cand``) and
    not within ε of one it ``kept`` (``lists``: the neighbour lists ``(starts,
    members)`` at ε)."""
    starts, members = lists
    unseen = np.ones(cand.size, dtype=bool)
    unseen[seen] = False
    near = np.zeros(len(starts) - 1, dtype=bool)
    for s in kept.tolist():
        near[members[starts[s]:starts[s + 1]]] = True
    return cand[unseen & ~near[cand]]


def shuffle_bounds(opened: np.ndarray) -> np.ndarray:
    """(sum(f − 1),) int64: for each count ``f`` of ``opened`` (in order) ``f, f − 1, ...,
    2``, the bounds of the Fisher–Yates swap partners of positions ``f − 1`` down to 1
    (``rng.integers(0, bounds)``: each uniform in [0, i] for position i)."""
    return np.concatenate([np.arange(f, 1, -1, dtype=np.int64) for f in opened.tolist()] + [np.zeros(0, np.int64)])


def uniform_draws(cand: np.ndarray, k: int, draws: int, rng: np.random.Generator, thin, lists) -> list:
    """``draws`` uniform draws of ``k`` features of a scan: each the scan's candidates in a
    uniformly random order, thinned (``thin(order)``: suppression at ε to ``k``,
    :func:`gradedge.experiments.scoring.protocol.suppress`), the order read lazily.

    ``cand``: the candidates (c sample indices, ascending); ``lists``: the scan's
    neighbour lists at ε.  Generator calls, in order (none when ``k``, ``draws`` or
    c is 0): one ``rng.integers(0, c, size=(draws, batch_width(k)))``, each row read
    as positions into ``cand``, repeats dropped (:func:`first_seen`).  A row that runs
    out with fewer than ``k`` kept while some candidate is still open
    (:func:`free_candidates`, f of them) goes on through the open ones in random
    order: for all such rows at once (by draw) one ``rng.integers(0,
    shuffle_bounds(fs))`` (none if that is empty), each row's open candidates
    (ascending) shuffled by Fisher–Yates with its f − 1 numbers in turn (position i,
    from f − 1 down to 1, swapped with position u, u uniform in [0, i]: a uniform
    permutation), then thinned after the row.  Returns the kept sample indices of
    each draw (int64).

    Why this is a uniformly random order: relabelling the candidates leaves a row's law
    unchanged and maps its sequence of distinct values (J of them) to the relabelled
    sequence, J unchanged; so given J = j the sequence is equally likely to be any
    ordered j-tuple of distinct candidates: the first j of a uniform permutation,
    which a uniform permutation of the c − j unseen (fresh numbers, independent of
    the row) completes.  Of those, one within ε of a kept feature is passed over
    wherever it comes (suppression only adds to what is blocked), and the order a
    uniform permutation of the unseen gives the open ones is a uniform permutation of
    them: so the row, then a permutation of the open ones only, keeps what the whole
    order would.  Suppression reads an order only up to its k-th kept feature, so a
    row that yields k needs no more of it: each draw has exactly the law of a full
    ``rng.permutation`` of the candidates, thinned (the law, not the numbers)."""
    if k == 0 or draws == 0 or cand.size == 0:
        return [np.zeros(0, dtype=np.int64)] * draws
    batch = rng.integers(0, cand.size, size=(draws, batch_width(k)))
    out, short = [], []  # short: (draw, its distinct positions, its open candidates)
    for d, row in enumerate(batch):
        seen = first_seen(row)
        out.append(thin(cand[seen]))
        if len(out[d]) < k:  # ran out: the order goes on with the open candidates
            free = free_candidates(cand, seen, out[d], lists)
            if free.size:
                short.append((d, seen, free))
    bounds = shuffle_bounds(np.array([f.size for _, _, f in short], dtype=np.int64))
    picks = iter(rng.integers(0, bounds).tolist() if bounds.size else [])
    for d, seen, free in short:
        order = free.copy()
        for i in range(order.size - 1, 0, -1):
            j = next(picks)
            order[i], order[j] = order[j], order[i]
        out[d] = thin(np.concatenate([cand[seen], order]))
    return out


def rotated_draws(candidate: np.ndarray, chosen: np.ndarray, draws: int, rng: np.random.Generator) -> list:
    """``draws`` rotated draws of a scan's selection ``chosen`` (sample indices): shifted
    by a uniform number of samples in [1, n) (n = len(candidate); one
    ``rng.integers(1, n, size=draws)``, none for an empty selection, n < 2 or no
    draw, which keep ``chosen`` as it is), the samples on no ``candidate`` dropped."""
    n = len(candidate)
    if chosen.size == 0 or n < 2 or draws == 0:
        return [chosen] * draws
    out = []
    for shift in rng.integers(1, n, size=draws).tolist():
        shifted = (chosen + shift) % n
        out.append(shifted[candidate[shifted]])
    return out
