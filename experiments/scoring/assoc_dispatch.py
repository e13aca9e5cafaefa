"""The association's compiled path: the optional extension, its batches and threads.

:mod:`gradedge.experiments.scoring._assoc` (``setup.py``; an exact port of the Python
search, see ``_assoc.h``) is imported here if it was built; :func:`compiled_counts`
and :func:`compiled_groups` run one input on it, :func:`batch_rows` many draws split
over :func:`batch_threads` threads (the compiled search releases the GIL).  Each
returns ``None`` where the input is too large for the compiled bitsets, so that
:mod:`gradedge.experiments.scoring.association` runs the Python path instead.
"""

from __future__ import annotations

import os

import numpy as np

from gradedge.experiments.cpus import usable_cpus
from gradedge.experiments.scoring.cliques import budget_message
from gradedge.experiments.scoring.clusters import Prepared

try:  # the optional compiled search (setup.py; exact port of the Python one)
    from gradedge.experiments.scoring import _assoc

    #: Why :mod:`gradedge.experiments.scoring._assoc` is not used, or ``None`` when it is importable.
    ASSOC_UNAVAILABLE: str | None = None
except ImportError as exc:  # not built (no C compiler at install), or a CPU it refuses: the Python path
    _assoc = None
    ASSOC_UNAVAILABLE = str(exc) or "not built"

__all__ = ["ASSOC_UNAVAILABLE", "built", "batch_threads", "batch_rows", "compiled_counts", "compiled_groups",
           "rows_to_counts"]


def built() -> bool:
    """Whether the compiled extension is importable (read at each call: the tests swap it)."""
    return _assoc is not None


#: Draws per thread below which
#: :func:`gradedge.experiments.scoring.association.repeat_counts_batch` does not split a batch.
_MIN_DRAWS_PER_THREAD = 8


def batch_threads() -> int:
    """Threads :func:`gradedge.experiments.scoring.association.repeat_counts_batch` splits a compiled batch over.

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


def batch_rows(flat: np.ndarray, per_draw: int, dim: int, ks: list[int], uniq: list[float], draws: int,
               max_nodes) -> list:
    """The compiled batch's per-draw results, the draws split over :func:`batch_threads`.

    ``flat``: the ``draws`` point sets of :func:`gradedge.experiments.scoring.association.repeat_counts_batch`
    flattened, ``per_draw`` floats each; ``max_nodes``: the search budget per round.
    Per draw: the rows of counts, ``None`` (too large for the bitsets) or the round
    (an ``int``) past the budget.
    """
    workers = min(batch_threads(), draws // _MIN_DRAWS_PER_THREAD)
    limit = int(max_nodes)
    if workers <= 1:
        return _assoc.repeat_counts_batch(flat, dim, ks, uniq, limit, draws)
    from concurrent.futures import ThreadPoolExecutor

    cuts = [draws * w // workers for w in range(workers + 1)]

    def part(w: int) -> list:
        lo, hi = cuts[w], cuts[w + 1]
        return _assoc.repeat_counts_batch(flat[lo * per_draw:hi * per_draw], dim, ks, uniq, limit, hi - lo)

    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="gradedge-assoc") as pool:
        return [rows for rows_w in pool.map(part, range(workers)) for rows in rows_w]


def compiled_counts(pts: list[np.ndarray], radii_t: tuple[float, ...], max_nodes):
    """:func:`gradedge.experiments.scoring.association.repeat_counts` on the extension, or
    ``None`` to run the Python path.

    ``None`` when the input is too large for the compiled bitsets.  ``ValueError``
    past ``max_nodes`` search nodes, where the Python search raises too.
    """
    uniq = list(dict.fromkeys(radii_t))
    xy = np.concatenate(pts, axis=0)
    rows = _assoc.repeat_counts(xy.reshape(-1), xy.shape[1], [len(p) for p in pts], uniq, int(max_nodes))
    if isinstance(rows, int):  # past the search budget in round `rows`, as the Python search counts it
        raise ValueError(budget_message(rows, max_nodes))
    if rows is None:
        return None
    return rows_to_counts(rows, uniq, radii_t)


def rows_to_counts(rows, uniq: list[float], radii_t: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The compiled rows (per unique radius, group counts by size 2 .. n_poses) as the
    (all poses, at least two) counts per requested radius."""
    by_r = {r: (row[-1] if row else 0, sum(row)) for r, row in zip(uniq, rows)}
    return (np.array([by_r[r][0] for r in radii_t], dtype=np.int64),
            np.array([by_r[r][1] for r in radii_t], dtype=np.int64))


def compiled_groups(pts: list[np.ndarray], radii_t: tuple[float, ...], max_nodes):
    """The groups of :func:`gradedge.experiments.scoring.association.associate_radii` from the extension, or ``None``.

    The compiled greedy returns the canonical order and, per radius, the accepted
    groups as (sorted canonical members, diameter) — what
    :func:`gradedge.experiments.scoring.clusters.groups` returns.  Returned as
    ``(prep, {radius: groups})``, the unique radii in the order given, with ``prep`` a
    :class:`~gradedge.experiments.scoring.clusters.Prepared` holding the counts and the
    canonical ``xy``, ``pose`` and ``local``, from which the association module builds
    the result exactly as from Python's groups.  ``None`` or ``ValueError`` as for
    :func:`compiled_counts`.
    """
    uniq = list(dict.fromkeys(radii_t))
    xy = np.concatenate(pts, axis=0)
    got = _assoc.groups(xy.reshape(-1), xy.shape[1], [len(p) for p in pts], uniq, int(max_nodes))
    if isinstance(got, int):
        raise ValueError(budget_message(got, max_nodes))
    if got is None:
        return None
    order, per_r = got
    order = np.array(order, dtype=np.int64)
    prep = Prepared()
    counts = np.array([len(p) for p in pts], dtype=np.int64)
    prep.n_poses, prep.counts = len(pts), counts
    pose = np.repeat(np.arange(len(pts)), counts)
    local = np.arange(len(pose)) - np.repeat(np.cumsum(counts) - counts, counts)
    prep.xy, prep.pose, prep.local = xy[order], pose[order], local[order]
    return prep, dict(zip(uniq, per_r))
