"""Detection on a multi-beam ladar: every ring is its own on-line stream.

A multi-beam ladar fires its rings together, column by column as the head turns, so
samples arrive as blocks of columns: (rings, k) ranges and variances.  Section 2's
change of gradient does not depend on the elevation α of the scan cone, so each
ring's row goes through an unchanged detector of its own (one instance per ring,
its own γ).  :class:`RingStreams` does that in the calling thread;
:class:`ParallelRingStreams` splits the rings among worker processes or threads
that each own their rings' detectors, so the streams keep their state across
blocks.  ``benchmarks/multibeam.py`` measures the three on an OS1-128's stream.

A sweep ends each ring's scan (:meth:`RingStreams.end_sweep`): an on-line detector
is reset there (a ring's turn is one scan, as a 2-D sweep is), a whole-scan
baseline (``curvature``, ``split_merge``) detects its buffered scan then.  So the
events of a sweep are exactly those of :func:`gradedge.detect` on each ring alone
(``tests/unit/gradedge/test_multiring.py``), whatever the blocks.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence

import numpy as np

from gradedge.api import make_detector
from gradedge.errors import GradedgeError
from gradedge.events import STREAM_KINDS, Event

__all__ = ["RingStreams", "ParallelRingStreams", "MODES"]

#: How :class:`ParallelRingStreams` runs its workers.
MODES = ("process", "thread")


def _block(name: str, value, rings: int) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[0] != rings:
        raise GradedgeError(f"{name} must be a (rings, k) block with {rings} rows, got shape {arr.shape}")
    return arr


class RingStreams:
    """One detector of kind ``detector`` per ring, fed a block of columns at a time.

    Parameters
    ----------
    detector : str
        A name in :data:`gradedge.DETECTORS`.
    angle_increments : sequence of float
        γ of each ring (rad), > 0; one detector per entry.
    **config
        Detector parameters (``gate``, ``range_min``, ``range_max``, ...), the same
        for every ring but ``seed`` (the ``random`` control's): ring ``k`` is given
        ``[*seed, first_ring + k]``, so that the rings draw independent numbers rather
        than fire at the same samples.
    first_ring : int
        The sensor's ring number of the first entry (a worker's slice of the rings).
    """

    def __init__(self, detector: str, angle_increments: Sequence[float], *, first_ring: int = 0, **config):
        incs = [float(g) for g in angle_increments]
        if not incs:
            raise GradedgeError("angle_increments must list at least one ring")
        self.detector = detector
        self.detectors = [make_detector(detector, g, **_ring_config(config, first_ring + k))
                          for k, g in enumerate(incs)]

    @property
    def n_rings(self) -> int:
        return len(self.detectors)

    def feed(self, ranges, variances) -> list[list[Event]]:
        """Feed a block: ``ranges``, ``variances`` (rings, k) float (m, m²), column
        ``j`` the next sample of every ring.  Returns each ring's new events, in order."""
        r = _block("ranges", ranges, self.n_rings)
        v = _block("variances", variances, self.n_rings)
        if r.shape != v.shape:
            raise GradedgeError(f"ranges and variances must have the same shape, got {r.shape} and {v.shape}")
        return [d.feed(r[k], v[k]) for k, d in enumerate(self.detectors)]

    def feed_ring(self, ring: int, ranges, variances) -> list[Event]:
        """Feed ring ``ring`` alone ((k,) each): rings of different sample counts."""
        return self.detectors[ring].feed(ranges, variances)

    def end_sweep(self) -> list[list[Event]]:
        """End every ring's scan: a whole-scan detector's feature events now (``end_scan``),
        none for an on-line one; every stream starts afresh (sample index 0)."""
        out = []
        for d in self.detectors:
            if d.whole_scan:
                res = d.end_scan()
                out.append([e for e in res.events if e.kind not in STREAM_KINDS])
            else:
                d.reset()
                out.append([])
        return out


def _ring_config(config: dict, k: int) -> dict:
    if "seed" not in config:
        return config
    seed = config["seed"]
    seed = list(seed) if isinstance(seed, (list, tuple)) else [seed]
    return {**config, "seed": seed + [k]}


def _worker(conn, detector, incs, first, config):  # a worker process: its rings' streams
    streams = RingStreams(detector, incs, first_ring=first, **config)
    while True:
        msg = conn.recv()
        if msg is None:
            break
        op, r, v = msg
        try:
            conn.send(("ok", streams.feed(r, v) if op == "feed" else streams.end_sweep()))
        except Exception as exc:  # a plugin's step raising, say: the parent raises it again
            user = isinstance(exc, GradedgeError)
            conn.send(("error", (user, f"{type(exc).__name__}: {exc}" if not user else str(exc))))
    conn.close()


class ParallelRingStreams:
    """:class:`RingStreams` split among ``workers`` processes or threads.

    Ring ``k`` goes to worker ``k * workers // n_rings`` (contiguous slices).  The
    compiled kernel holds the GIL, so threads share one core; processes each get
    one (``benchmarks/multibeam.py``).  Use as a context manager, or :meth:`close`.
    Same arguments as :class:`RingStreams`, plus ``workers`` (>= 1) and ``mode``
    (:data:`MODES`).
    """

    def __init__(self, detector: str, angle_increments: Sequence[float], *, workers: int = 2,
                 mode: str = "process", **config):
        incs = [float(g) for g in angle_increments]
        if mode not in MODES:
            raise GradedgeError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= max(1, len(incs)):
            raise GradedgeError(f"workers must be an integer from 1 to the number of rings ({len(incs)}), "
                                f"got {workers!r}")
        RingStreams(detector, incs[:1], **config)  # bad names and parameters fail here, in the caller
        self.mode, self.n_rings = mode, len(incs)
        cuts = [k * len(incs) // workers for k in range(workers + 1)]
        self._slices = [slice(a, b) for a, b in zip(cuts[:-1], cuts[1:])]
        self._procs, self._conns, self._local = [], [], []
        if mode == "process":
            import multiprocessing as mp

            ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
            for s in self._slices:
                a, b = ctx.Pipe()
                proc = ctx.Process(target=_worker, args=(b, detector, incs[s], s.start, config), daemon=True)
                proc.start()
                b.close()  # the child's end: a worker that dies is then an EOFError here, not a hang
                self._procs.append(proc)
                self._conns.append(a)
        else:
            self._local = [RingStreams(detector, incs[s], first_ring=s.start, **config) for s in self._slices]

    def _run(self, op: str, r=None, v=None) -> list[list[Event]]:
        if self.mode == "process":
            for conn, s in zip(self._conns, self._slices):
                conn.send((op, None if r is None else r[s], None if v is None else v[s]))
            out, error = [], None
            for conn in self._conns:  # every worker's answer, so none is left in a pipe
                try:
                    status, value = conn.recv()
                except EOFError:
                    raise RuntimeError("a ring worker process ended unexpectedly") from None
                if status == "ok":
                    out.extend(value)
                elif error is None:
                    error = value
            if error is not None:
                user, message = error
                raise (GradedgeError if user else RuntimeError)(message)
            return out
        results: list = [None] * len(self._local)
        errors: list = []

        def job(i, streams, s):
            try:
                results[i] = streams.feed(r[s], v[s]) if op == "feed" else streams.end_sweep()
            except BaseException as exc:  # raised again in the caller's thread below
                errors.append(exc)

        threads = [threading.Thread(target=job, args=(i, st, s)) for i, (st, s) in
                   enumerate(zip(self._local, self._slices))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        if errors:
            raise errors[0]
        return [events for part in results for events in part]

    def feed(self, ranges, variances) -> list[list[Event]]:
        """As :meth:`RingStreams.feed`."""
        r = np.ascontiguousarray(_block("ranges", ranges, self.n_rings))
        v = np.ascontiguousarray(_block("variances", variances, self.n_rings))
        if r.shape != v.shape:
            raise GradedgeError(f"ranges and variances must have the same shape, got {r.shape} and {v.shape}")
        return self._run("feed", r, v)

    def end_sweep(self) -> list[list[Event]]:
        """As :meth:`RingStreams.end_sweep`."""
        return self._run("end")

    def close(self) -> None:
        """Stop the worker processes (idempotent)."""
        for conn in self._conns:
            try:
                conn.send(None)
                conn.close()
            except OSError:
                pass
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():  # pragma: no cover
                proc.terminate()
        self._conns, self._procs = [], []

    def __enter__(self) -> "ParallelRingStreams":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
