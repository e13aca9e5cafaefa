"""The repeatability run's figures, drawn in worker processes while the run computes.

Drawn one after the other in the main process, the default run's four figures cost
about 1.4 s of its 3.5 s: importing matplotlib 0.5 s, drawing and writing 0.9 s
(``benchmarks/repeatability.py``).  Neither needs the simulator, so here they go to a
small pool of worker processes:

* :func:`figure_pool` starts a ``forkserver`` at once, preloading matplotlib and
  :mod:`gradedge.experiments.viz.plots`; the server imports them while the main process imports
  PyBullet and simulates, and each worker is a fork of the server, which
  has never loaded PyBullet or started a thread.  No figure is drawn in a process
  that forked a PyBullet client.
* :class:`RepeatabilityFigures` hands the finished run's figures to the pool
  (:meth:`~RepeatabilityFigures.submit_rest`, once the result is computed: the
  computation knows nothing of figures) and waits for them while the other files are
  written.  The workers get only light, picklable data
  (:class:`gradedge.experiments.viz.plots.PoseFigureData`,
  :class:`~gradedge.experiments.viz.plots.RepeatFigureData`, the truth dict) and run the
  very functions :func:`gradedge.experiments.viz.plots.save_repeatability_figures` runs,
  so the files are the same bytes either way (``tests/integration/test_figure_jobs.py``).

Serial fallback (the figures drawn in the main process at the end, as before): when
asked (``GRADEDGE_FIGURE_WORKERS=0``, or ``workers=0``), on a machine with one usable
core, where the ``forkserver`` start method does not exist (Windows), in a process that
is itself a multiprocessing child, when the pool cannot start, and, figure by figure,
when a worker dies (a figure whose function raises is an error, not a fallback).

Each worker imports the main module, as multiprocessing's workers do: a script that
calls :func:`gradedge.experiments.cli.main` must do so under ``if __name__ == "__main__":``.

The workers end with the process that started the pool, whatever ends it (a
SIGKILL included): each watches a pipe whose only writer is that process
(:func:`_exit_with_parent`) and exits at its end of file.  Neither the workers'
parent nor a parent-death signal would do: a worker's parent is the forkserver, and
the forkserver (like multiprocessing's resource tracker) lives as long as any worker
holds its fds, so after a SIGKILL of the run all of them waited for each other
(four processes of ~70 MB each, with parent PID 1, for good).
"""

from __future__ import annotations

import logging
import os
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from pathlib import Path

from gradedge.errors import GradedgeError
from gradedge.experiments.cpus import usable_cpus

__all__ = ["WORKERS_ENV", "MAX_WORKERS", "FigureWorkersError", "figure_workers", "figure_pool",
           "RepeatabilityFigures"]

log = logging.getLogger(__name__)

#: Environment variable: how many worker processes draw the figures (0: none, draw them
#: in the main process).  Unset: :data:`MAX_WORKERS`, at most one per usable core.
WORKERS_ENV = "GRADEDGE_FIGURE_WORKERS"
#: Two workers: the run's four figures become ready in three batches (pose 0's two,
#: the truth curve, Fig. 12), and the machine the budget is set on has two cores.
MAX_WORKERS = 2
#: What the forkserver imports before it forks a worker; the cli module because every
#: worker imports the main module, for ``gradedge`` the console script that imports it.
PRELOAD = ["matplotlib.figure", "matplotlib.backends.backend_agg", "gradedge.experiments.viz.plots",
           "gradedge.experiments.viz.figure_jobs", "gradedge.experiments.cli"]


def _exit_with_parent(alive) -> None:
    """A pool worker's initializer: exit when the process that started the pool is gone.

    ``alive`` is the read end (a :class:`multiprocessing.connection.Connection`) of a
    pipe whose write end only that process holds, and never writes to: the read
    returns (end of file) exactly when the last copy of the write end is closed, i.e.
    when that process has ended, however it was ended.  A daemon thread waits for it,
    so the worker's drawing is not disturbed; no polling, and no pid that could be
    reused.
    """
    import threading

    def watch():
        try:
            alive.recv_bytes()
        except (EOFError, OSError):
            pass
        os._exit(1)  # the run is gone: nobody waits for this figure, and its folder is stale

    threading.Thread(target=watch, name="gradedge-parent-watch", daemon=True).start()


def _timed(fn, *args):
    """``fn(*args)`` in a worker, with when it started and ended (``time.time()``, s):
    what ``-v`` reports of each figure."""
    start = time.time()
    return fn(*args), start, time.time()


class FigureWorkersError(GradedgeError):
    """A bad :data:`WORKERS_ENV` value."""


def figure_workers(workers: int | None = None) -> int:
    """How many worker processes to draw figures in: ``workers`` if given, else
    :data:`WORKERS_ENV`, else :data:`MAX_WORKERS`; capped at the usable cores, and 0
    (draw in the main process) with one core or without the ``forkserver`` start method.

    Raises :class:`FigureWorkersError` for a value that is not a whole number ≥ 0.
    """
    import multiprocessing

    if workers is None:
        raw = os.environ.get(WORKERS_ENV, "").strip()
        if raw:
            try:
                workers = int(raw)
            except ValueError:
                workers = -1
            if workers < 0:
                raise FigureWorkersError(f"{WORKERS_ENV}={raw[:40]!r}: expected a whole number of worker "
                                         f"processes >= 0 (0: draw the figures in the main process)")
        else:
            workers = MAX_WORKERS
    elif isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise FigureWorkersError(f"figure workers: expected a whole number >= 0, got {workers!r}")
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return 0
    if multiprocessing.parent_process() is not None:
        return 0  # a worker itself (e.g. one importing an unguarded main module): no pool of its own
    cores = usable_cpus()
    return 0 if cores < 2 else min(workers, cores)


@contextmanager
def figure_pool(workers: int | None = None):
    """A process pool for figures, or None (serial) — see :func:`figure_workers`.

    The forkserver is started on entry without waiting for it (its imports take about
    0.7 s), so that it works while the caller imports and computes; the workers are
    forked from it when the first figure is submitted.  On exit the pool is shut down,
    waiting for running figures and cancelling queued ones.  Should this process end
    without that (a SIGKILL), the workers exit by themselves (:func:`_exit_with_parent`),
    and with them the forkserver and the resource tracker.
    """
    n = figure_workers(workers)
    pool = None
    pipe = ()
    if n:
        try:
            import multiprocessing
            from multiprocessing import forkserver

            ctx = multiprocessing.get_context("forkserver")
            ctx.set_forkserver_preload(PRELOAD)
            # Start the server now: otherwise the first submit starts it and waits for
            # its imports in the main thread.
            forkserver.ensure_running()
            # Made after the server started, so that only this process holds the write end.
            pipe = ctx.Pipe(duplex=False)
            pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_exit_with_parent,
                                       initargs=(pipe[0],))
        except (OSError, ValueError, ImportError, AttributeError) as exc:
            log.debug(f"figure workers unavailable, drawing in the main process: {exc}")
            pool = None
    if pool is not None:
        log.debug(f"figures: {n} worker processes")
    try:
        yield pool
    finally:
        try:
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)
        finally:
            for end in pipe:
                end.close()  # a worker still alive now sees the end of file and exits


class RepeatabilityFigures:
    """The repeatability run's four figures in ``run_dir``, drawn in ``pool``, or in this
    process by :meth:`finish` when ``pool`` is None.

    Give it a finished :class:`~gradedge.experiments.pipeline.scene_run.RepeatabilityResult`
    (:meth:`submit_rest`, then :meth:`finish`, as
    :func:`gradedge.experiments.pipeline.output.write_result` does); use it as a context
    manager so that a failed run cancels the figures and waits for the running ones
    before the results folder is discarded.
    """

    def __init__(self, run_dir, options=None, pool: ProcessPoolExecutor | None = None):
        self.run_dir = Path(run_dir)
        self.options = options
        self.pool = pool
        # stem -> (function, args, None or the submission: a future of the pool's future)
        self._jobs: dict = {}
        self._submitter = None  # the thread that hands figures to the pool
        #: stem -> "worker" or "main": where each figure was drawn, once :meth:`finish` returned
        self.drawn_in: dict[str, str] = {}
        self._submitted: dict[str, float] = {}  # stem -> time.time() of its submission

    # ------------------------------------------------------------------- results
    def submit_rest(self, result) -> None:
        """Submit the figures not submitted yet (all of them, the first time)."""
        from gradedge.experiments.viz.plots import REPEATABILITY_FIGURES

        self._submit(result, [p for p in REPEATABILITY_FIGURES if p not in self._jobs])

    def finish(self, result) -> list[Path]:
        """:meth:`submit_rest`, then wait for every figure (drawing in this process those
        without a worker); their paths in the order of
        :data:`gradedge.experiments.viz.plots.REPEATABILITY_FIGURES`."""
        from gradedge.experiments.viz.plots import REPEATABILITY_FIGURES

        self.submit_rest(result)
        t0 = time.perf_counter()
        paths = []
        for part in REPEATABILITY_FIGURES:
            if part not in self._jobs:
                continue  # no truth curve
            fn, args, submission = self._jobs[part]
            future = None if submission is None else self._pool_future(part, submission)
            if future is not None:
                try:
                    path, start, end = future.result()
                    paths.append(path)
                    self.drawn_in[part] = "worker"
                    log.debug(f"figure {part}: queued {start - self._submitted[part]:.3f} s, drawn in a worker "
                              f"in {end - start:.3f} s, {time.time() - end:.3f} s before this process had it")
                    continue
                except BrokenProcessPool as exc:
                    log.debug(f"figure worker died ({exc}); drawing {part} in the main process")
            paths.append(fn(*args))
            self.drawn_in[part] = "main"
        self._close_submitter()
        in_workers = sum(v == "worker" for v in self.drawn_in.values())
        log.debug(f"figures: {in_workers} drawn in workers, {len(paths) - in_workers} in this process; "
                  f"{time.perf_counter() - t0:.3f} s waiting and drawing here")
        return paths

    def _submit(self, partial, parts) -> None:
        from gradedge.experiments.viz.plots import repeatability_figure_jobs

        for part, fn, args in repeatability_figure_jobs(partial, self.run_dir, self.options, parts):
            future = None
            if self.pool is not None:
                if self._submitter is None:
                    from concurrent.futures import ThreadPoolExecutor

                    self._submitter = ThreadPoolExecutor(max_workers=1, thread_name_prefix="gradedge-figures")
                # Handed to the pool from a thread: the pool forks its workers from the
                # forkserver at the first submits, which waits until the server has
                # imported matplotlib (0.3 s of the default run after its first scan);
                # this process goes on simulating meanwhile.  One thread: in order.
                future = self._submitter.submit(self._to_pool, part, fn, args)
            self._jobs[part] = (fn, args, future)

    def _to_pool(self, part, fn, args):
        """In the submitting thread: the pool's future of one figure."""
        future = self.pool.submit(_timed, fn, *args)
        self._submitted[part] = time.time()
        return future

    def _pool_future(self, part, submission):
        """The pool's future of ``part``, or None when it could not be handed to the pool."""
        try:
            return submission.result()
        except Exception as exc:  # noqa: BLE001 - a broken pool, a forkserver gone (EOFError), ...:
            # whatever stopped the hand-off, the figure is drawn here instead
            log.debug(f"figure pool unavailable ({type(exc).__name__}: {exc}); drawing {part} in the main process")
            return None

    def _close_submitter(self) -> None:
        if self._submitter is not None:
            self._submitter.shutdown(wait=True)
            self._submitter = None

    def cancel(self) -> None:
        """Cancel the figures not started and wait for the running ones.  Raises
        nothing: it runs while another error (or an interrupt) is on its way out."""
        try:
            for _fn, _args, submission in self._jobs.values():
                if submission is not None:
                    submission.cancel()  # not handed to the pool yet: never will be
            futures = []
            for part, (_fn, _args, submission) in self._jobs.items():
                if submission is not None and not submission.cancelled():
                    try:
                        future = self._pool_future(part, submission)
                    except BaseException:  # noqa: BLE001 - interrupted waiting for the hand-off
                        continue
                    if future is not None:
                        future.cancel()
                        futures.append(future)
            for future in futures:
                if not future.cancelled():
                    try:
                        future.exception()
                    except BaseException:  # noqa: BLE001 - only waiting for it to end
                        pass
        finally:
            self._close_submitter()

    def __enter__(self) -> "RepeatabilityFigures":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is not None:
            self.cancel()
        return False
