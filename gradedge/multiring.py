"""Detection on a multi-beam ladar: every ring is its own on-line stream.

A multi-beam ladar fires its rings together, column by column as the head turns, so
samples arrive as blocks of columns: (rings, k) ranges and variances.  Section 2's
change of gradient does not depend on the elevation α of the scan cone, so each
ring's row goes through an unchanged detector of its own (one instance per ring,
its own γ).  :class:`RingStreams` does that in the calling thread;
:class:`ParallelRingStreams` splits the rings among worker processes or threads
that each own their rings' detectors, so the streams keep their state across
blocks.  ``benchmarks/multibeam.py`` measures the three on an OS1-128's stream.

The compiled kernel's kinds (``gradient``, ``unscented``, ``planar`` on
:data:`gradedge.KERNEL` ``"c"``) take a block in one call,
:data:`gradedge.stream.feed_block` (``gradedge/_kernel_block.c``):
every ring's samples run in C with the GIL released, and the events become Python
objects once it is back — the same events, in the same order, as each ring's own
``feed``.  That saves a Python call per ring and block (a few µs, a hundred samples'
worth), and lets :class:`ParallelRingStreams`' threads run on both cores.  Every other
detector — the Python reference (``kernel="python"``, ``GRADEDGE_KERNEL=python``, an
install without a compiler), a subclass that overrides the stream, the baselines, the
controls and plugins — is fed ring by ring as before, holding the GIL.

A sweep ends each ring's scan (:meth:`RingStreams.end_sweep`): an on-line detector
is reset there (a ring's turn is one scan, as a 2-D sweep is), a whole-scan
baseline (``curvature``, ``split_merge``) detects its buffered scan then.  So the
events of a sweep are exactly those of :func:`gradedge.detect` on each ring alone
(``tests/unit/gradedge/test_multiring.py``), whatever the blocks.
"""

from __future__ import annotations

import mmap
import queue
import threading
from collections.abc import Sequence

import numpy as np

from gradedge.api import make_detector
from gradedge.arrays import real_array
from gradedge.errors import GradedgeError
from gradedge.events import Event
from gradedge.stream import KernelBlock as _Block
from gradedge.stream import feed_block as _feed_block

__all__ = ["RingStreams", "ParallelRingStreams", "MODES", "SHARED_BLOCK_BYTES"]

#: How :class:`ParallelRingStreams` runs its workers.
MODES = ("process", "thread")


def _block(name: str, value, rings: int) -> np.ndarray:
    arr = real_array(name, value)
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
        ``[*seed, first_ring + k * ring_step]``, so that the rings draw independent
        numbers rather than fire at the same samples.
    first_ring, ring_step : int
        The sensor's ring number of the first entry, and the step between entries (a
        worker's share of the rings: every ``ring_step``-th from ``first_ring``).
    blockwise : bool
        False: feed ring by ring even where the block call could (the reference it is
        tested and measured against).  :attr:`blockwise` says which path runs.
    """

    def __init__(self, detector: str, angle_increments: Sequence[float], *, first_ring: int = 0,
                 ring_step: int = 1, blockwise: bool = True, **config):
        incs = [float(g) for g in angle_increments]
        if not incs:
            raise GradedgeError("angle_increments must list at least one ring")
        self.detector = detector
        self.detectors = [make_detector(detector, g, **_ring_config(config, first_ring + k * ring_step))
                          for k, g in enumerate(incs)]
        # The compiled states, when every ring runs on one (a detector has one only where
        # the kernel stands in for all of its stream methods): one call per block.
        states = tuple(d.compiled_state for d in self.detectors)
        ok = blockwise and _feed_block is not None and all(c is not None for c in states)
        self._states = states if ok else None

    @property
    def blockwise(self) -> bool:
        """Whether a block runs in one compiled call without the GIL (else ring by ring)."""
        return self._states is not None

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
        if self._states is not None:
            return _feed_block(self._states, r, v)
        return [d.feed(r[k], v[k]) for k, d in enumerate(self.detectors)]

    def feed_ring(self, ring: int, ranges, variances) -> list[Event]:
        """Feed ring ``ring`` alone ((k,) each): rings of different sample counts.  ``ring``
        is 0 to the number of rings − 1 (a negative one would silently feed another)."""
        return self.detectors[_ring_index(ring, len(self.detectors))].feed(ranges, variances)

    def end_sweep(self) -> list[list[Event]]:
        """End every ring's scan: a whole-scan detector's feature events now (``end_scan``),
        none for an on-line one; every stream starts afresh (sample index 0)."""
        out = []
        for d in self.detectors:
            # a whole-scan detector's features, checked as run() checks them; then afresh
            # either way (a plugin's end_scan() need not reset its stream)
            out.append(d.end_scan_features(d.samples_seen) if d.whole_scan else [])
            d.reset()
        return out


def _ring_index(ring, n: int) -> int:
    """``ring`` as an index of ``n`` rings, or a ``ValueError`` naming it and the range."""
    if isinstance(ring, bool) or not isinstance(ring, (int, np.integer)) or not 0 <= ring < n:
        raise GradedgeError(f"ring must be an integer from 0 to {n - 1} (the streams have {n} rings), got {ring!r}")
    return int(ring)


def _ring_config(config: dict, k: int) -> dict:
    if "seed" not in config:
        return config
    seed = config["seed"]
    seed = list(seed) if isinstance(seed, (list, tuple)) else [seed]
    return {**config, "seed": seed + [k]}


def _run_slice(streams: RingStreams, op: str, r, v) -> tuple:
    """``(True, events)`` of one slice's feed or end_sweep, or ``(False, the exception)``."""
    try:
        return True, streams.feed(r, v) if op == "feed" else streams.end_sweep()
    except BaseException as exc:  # raised again in the caller's thread
        return False, exc


class _RingThread:
    """A thread that owns one slice's :class:`RingStreams` for the pool's life: a block
    costs a queue hand-off, not a thread start (~100 µs, a fifth of a 128-column block
    of an OS1-128).  Its jobs: ``(op, r, v)`` of its slice, answered on ``results``, or
    a ``_kernel.Block`` to share, answered by the block's ``run`` in the caller."""

    def __init__(self, streams: RingStreams):
        self.jobs: queue.SimpleQueue = queue.SimpleQueue()
        self.results: queue.SimpleQueue = queue.SimpleQueue()
        self.thread = threading.Thread(target=self._loop, args=(streams,), daemon=True)
        self.thread.start()

    def _loop(self, streams: RingStreams) -> None:
        while (job := self.jobs.get()) is not None:
            if isinstance(job, tuple):
                self.results.put(_run_slice(streams, *job))
            else:  # a _kernel.Block: take rings while any is left; the caller has the events
                job.share()
            job = None  # not held until the next job comes


#: Bytes of the memory a process pool shares with its workers for the blocks (ranges and
#: variances of every ring): 4 MiB, an OS1-128's whole sweep; a wider block goes by pipe.
SHARED_BLOCK_BYTES = 4 << 20


def _shared_block(shm, shape):
    """The ranges and variances of a block of ``shape`` (rings, k) in ``shm``: views."""
    r = np.ndarray(shape, np.float64, shm)
    return r, np.ndarray(shape, np.float64, shm, offset=r.nbytes)


def _worker(conn, detector, incs, first, step, config, shm=None):  # a worker process: its rings' streams
    streams = RingStreams(detector, incs, first_ring=first, ring_step=step, **config)
    while True:
        msg = conn.recv()
        if msg is None:
            break
        op, r, v = msg
        if op == "shared":  # the whole block in shm, r its shape: this worker's rows, no copy
            r, v = (a[first::step] for a in _shared_block(shm, r))
            op = "feed"
        try:
            conn.send(("ok", streams.feed(r, v) if op == "feed" else streams.end_sweep()))
        except Exception as exc:  # a plugin's step raising, say: the parent raises it again
            user = isinstance(exc, GradedgeError)
            conn.send(("error", (user, f"{type(exc).__name__}: {exc}" if not user else str(exc))))
    conn.close()


class ParallelRingStreams:
    """:class:`RingStreams` split among ``workers`` processes or threads.

    Ring ``k``'s detector lives in worker ``k % workers``: neighbouring rings see
    alike (an OS1-128's upper half is mostly sky, invalid samples that cost little, its
    lower half the ground), so every worker gets an even share.  Processes each get a
    core whatever the detector, but pay for the hand-off: a block goes through memory
    shared at the fork (:data:`SHARED_BLOCK_BYTES`; by pipe where wider, or where
    workers are spawned), the events come back pickled through a pipe
    (``benchmarks/multibeam.py``).

    Threads: the calling thread and ``workers - 1`` threads started once.  Where
    :attr:`RingStreams.blockwise` (the compiled kinds), a block is one
    ``_kernel.Block`` that every thread runs without the GIL, each taking the next ring
    not yet taken, and the calling thread returns the events of all (so the work
    balances itself whatever the rings cost, and no thread waits on a queue for a
    result: ``gradedge/_kernel_block.c``); ``end_sweep`` runs in the calling thread.
    Any other detector holds the GIL, so its threads (each its own rings) share one
    core.  Use as a context manager, or :meth:`close`.  Same arguments as
    :class:`RingStreams`, plus ``workers`` (>= 1) and ``mode`` (:data:`MODES`).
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
        self._slices = [slice(w, None, workers) for w in range(workers)]
        self._procs, self._conns, self._local, self._threads = [], [], [], []
        self._shared = None  # every ring's compiled state, in ring order (threads, blockwise)
        self._shm, self._shm_cols = None, 0
        if mode == "process":
            import multiprocessing as mp

            fork = "fork" in mp.get_all_start_methods()
            ctx = mp.get_context("fork" if fork else "spawn")
            # Blocks reach forked workers through memory mapped before the fork (by pipe, a
            # block is pickled, and read back 64 KiB at a time); wider ones, or spawned
            # workers, by pipe.
            self._shm_cols = SHARED_BLOCK_BYTES // (16 * len(incs)) if fork else 0
            self._shm = mmap.mmap(-1, 16 * len(incs) * self._shm_cols) if self._shm_cols else None
            for s in self._slices:
                a, b = ctx.Pipe()
                proc = ctx.Process(target=_worker, args=(b, detector, incs[s], s.start, s.step, config, self._shm),
                                   daemon=True)
                proc.start()
                b.close()  # the child's end: a worker that dies is then an EOFError here, not a hang
                self._procs.append(proc)
                self._conns.append(a)
        else:
            self._local = [RingStreams(detector, incs[s], first_ring=s.start, ring_step=s.step, **config)
                           for s in self._slices]
            self._threads = [_RingThread(st) for st in self._local[1:]]
            if _Block is not None and all(st.blockwise for st in self._local):
                states: list = [None] * self.n_rings
                for st, s in zip(self._local, self._slices):
                    states[s] = st._states
                self._shared = tuple(states)

    def _run(self, op: str, r=None, v=None) -> list[list[Event]]:
        if self.mode == "process":
            if op == "feed" and r.shape[1] <= self._shm_cols and self._conns:
                shared_r, shared_v = _shared_block(self._shm, r.shape)
                shared_r[...], shared_v[...] = r, v
                del shared_r, shared_v  # no view left on the map (close() unmaps it)
                for conn in self._conns:
                    conn.send(("shared", r.shape, None))
            else:
                for conn, s in zip(self._conns, self._slices):
                    conn.send((op, None if r is None else r[s], None if v is None else v[s]))
            parts, error = [], None
            for conn in self._conns:  # every worker's answer, so none is left in a pipe
                try:
                    status, value = conn.recv()
                except EOFError:
                    raise RuntimeError("a ring worker process ended unexpectedly") from None
                if status == "ok":
                    parts.append(value)
                elif error is None:
                    error = value
            if error is not None:
                user, message = error
                raise (GradedgeError if user else RuntimeError)(message)
            return self._merge(parts)

        def part(s):
            return (op, None if r is None else r[s], None if v is None else v[s])

        if self._shared is not None:
            if op == "feed":
                block = _Block(self._shared, r, v)
                try:
                    for worker in self._threads:
                        worker.jobs.put(block)
                except BaseException:  # a Ctrl-C here: the helpers may share it already
                    block.run()  # collect it, or its kernels stay busy and refuse every later call
                    raise
                return block.run()
            # resets: Python, each a µs; a hand-off to a thread would cost more
            return self._merge([st.end_sweep() for st in self._local])
        workers = self._threads
        for worker, s in zip(workers, self._slices[1:]):
            worker.jobs.put(part(s))
        outcomes = [_run_slice(self._local[0], *part(self._slices[0]))]
        if workers:
            outcomes += [worker.results.get() for worker in workers]  # every answer, so none is left behind
        else:  # one worker, or closed: the caller's thread runs every slice
            outcomes += [_run_slice(st, *part(s)) for st, s in zip(self._local[1:], self._slices[1:])]
        for ok, value in outcomes:
            if not ok:
                raise value  # the first slice's error, as the caller's own would be
        return self._merge([value for _, value in outcomes])

    def _merge(self, parts: list) -> list[list[Event]]:
        """Each worker's list of its rings' events, back in the sensor's ring order."""
        if not parts:  # a closed process pool
            return []
        out: list = [None] * self.n_rings
        for s, part in zip(self._slices, parts):
            out[s] = part
        return out

    def feed(self, ranges, variances) -> list[list[Event]]:
        """As :meth:`RingStreams.feed`."""
        # no copy: a thread's rows go to the block call as they are, a process's are
        # pickled (which copies them) anyway
        r = _block("ranges", ranges, self.n_rings)
        v = _block("variances", variances, self.n_rings)
        if r.shape != v.shape:
            raise GradedgeError(f"ranges and variances must have the same shape, got {r.shape} and {v.shape}")
        return self._run("feed", r, v)

    def end_sweep(self) -> list[list[Event]]:
        """As :meth:`RingStreams.end_sweep`."""
        return self._run("end")

    def close(self) -> None:
        """Stop the worker processes or threads (idempotent)."""
        for worker in self._threads:
            worker.jobs.put(None)
        for worker in self._threads:
            worker.thread.join(timeout=5)
        self._threads = []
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
        if self._shm is not None:
            self._shm.close()
            self._shm, self._shm_cols = None, 0

    def __enter__(self) -> "ParallelRingStreams":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass
