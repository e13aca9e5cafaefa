"""A run's per-window work on a Dask cluster, with the numbers of a run in one process.

:func:`run_windows` is what :func:`gradedge.experiments.pipeline.experiment.run_experiment`
does when given a ``client`` (``gradedge repeatability --scheduler ADDRESS`` or
``--workers N``, and ``repeatability3d``).  The source is read (a log, streamed scan by
scan) or simulated (a scene) in this process, as in a local run, and each window is
sent to the cluster once (scattered), where two tasks run on it:

1. :func:`window_work`: everything the window alone decides — the paper scorer's
   window (a log's: each scan detected and the window scored with its chance draws,
   :func:`~gradedge.experiments.pipeline.log_run.log_window_score`; a 3-D scene's window
   0: :class:`~gradedge.experiments.pipeline.three_d_run.ThreeDScorer`) and the
   protocol's features, views and selections at every (ε, count)
   (:func:`~gradedge.experiments.pipeline.run.window_views`,
   :func:`~gradedge.experiments.scoring.protocol.window_selections`).  Its result stays
   on its worker; what this process needs comes back (:func:`window_outcome`: the
   scores, the features without their frames, which counts select what ``None`` does);
2. :func:`window_table`: once every window's selections are in, which counts share
   ``None``'s cells (:func:`~gradedge.experiments.scoring.protocol.table_keys`, a
   decision over all windows) goes back, and the window's cells at every (ε, key) are
   scored where its views already are (:func:`~gradedge.experiments.scoring.protocol.window_cells`).

What spans windows stays here: the table's keys, the bootstrap over windows
(:func:`~gradedge.experiments.scoring.protocol.table_rows`), the run's aggregates, and a
2-D scene's paper score (one window scored against the whole scene's truth: it runs
here while the workers score the protocol).

Why this cut
------------
On the fr079 log (``repeatability --log``, its 65 windows and default table; CPU seconds
on one thread) the paper's window scores take 6.2 s (their chance draws nearly all of
it), the protocol's features, views and selections 0.5 s, its cells 5.3 s, and what
spans windows — reading the log with its visibility, the keys, the bootstrap — 0.3 s.
Distributing only the paper's windows would leave the cells here: 1.3× at best at 2
workers; only the cells, as ``(window, key)`` tasks, the chance draws: 1.3× too.  Both, per window, leave 0.3 s here: 1.95× at best, 1.85× measured
(``benchmarks/scaleout.py``).  One task per window and phase carries all of it, with
the views computed once and never moved (a 3-D window's views and neighbour lists
run to tens of MB); finer tasks (one per cell) would balance a run of few windows
better but send a window's views to every worker that takes one of its cells, and
coarser ones (a whole run per worker) are what a sweep already does.

The same numbers
----------------
Every random stream is seeded as in a local run, by what it draws for, never by where
or when it runs: window ``w``'s chance draws from ``[seed, 1000, w, k]``, scan ``s``'s
random control from ``[seed, 2000, s]``, the protocol's cell at (ε, key) of window ``w``
from ``[seed, 3000, w, *cell_key(ε, key)]`` and its bootstrap from ``[seed, 3000, 10**6,
*cell_key(ε, key)]``.  ``w`` is the window's place in the source's order, given here as
the windows are read; results are put back in that order, whatever order they finish
in.  A worker splits its chance draws over its threads
(:func:`~gradedge.experiments.scoring.assoc_dispatch.batch_threads`), which moves no
count.  So ``metrics.json`` is byte for byte a local run's
(``tests/integration/test_scaleout.py``).

The workers import gradedge themselves: a cluster's must have the same version, and a
detector ``module:Class`` must be importable there.  A log is read here and its windows
sent, so the workers need no access to it.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

__all__ = ["WindowJob", "WindowWork", "WindowOutcome", "window_work", "window_outcome", "window_table",
           "run_windows", "shippable"]


@dataclass(frozen=True)
class WindowJob:
    """What every window's task is told: the run's config (pinned and checked), whether
    a log run scores the variants, and the protocol's settings (None: not scored)."""

    run: object  # gradedge.experiments.run_config.RunConfig
    variants: bool = False
    protocol: object = None  # gradedge.experiments.pipeline.run.ProtocolSettings


@dataclass(eq=False)
class WindowWork:
    """One window's work on its worker (:func:`window_work`), kept there for :func:`window_table`.

    ``paper``: a log's :class:`~gradedge.experiments.scoring.window.WindowScore`, a 3-D
    scene's :class:`~gradedge.experiments.pipeline.three_d_run.ThreeDResult` (window 0),
    else None; ``features``/``views``: the protocol's, per frame; ``chosen[eps]``: the
    window's :func:`~gradedge.experiments.scoring.protocol.window_selections` at ``eps``;
    ``timings``: seconds (``detect_s``, ``score_s`` of a log's paper window,
    ``protocol_detect_s``)."""

    index: int
    paper: object = None
    features: list | None = None
    views: list | None = None
    chosen: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)


@dataclass(eq=False)
class WindowOutcome:
    """What comes back of a :class:`WindowWork` (:func:`window_outcome`): its ``paper``
    score (a 3-D result without its sweeps, which this process has), its protocol
    ``features`` with ``frame`` None (this process has the frames), ``same[eps]``: each
    count's :func:`~gradedge.experiments.scoring.protocol.selects_all`, and ``timings``."""

    index: int
    paper: object
    features: list | None
    same: dict
    timings: dict


def shippable(window):
    """``window`` as sent to a worker: its frames without their ``scene`` (the meshes,
    the same for every window and read by no per-window task)."""
    from gradedge.experiments.sources.frames import Window

    frames = [f if f.scene is None else dataclasses.replace(f, scene=None) for f in window.frames]
    return Window(window.index, frames, window.visible)


def window_work(job: WindowJob, window, w: int) -> WindowWork:
    """Task: window ``w``'s paper score and protocol views and selections (module docstring, 1)."""
    from gradedge.experiments.pipeline.run import window_views
    from gradedge.experiments.scoring import protocol

    run = job.run
    e = run.experiment
    out = WindowWork(w)
    if run.kind == "log":
        from gradedge.experiments.pipeline.log_run import log_window_score

        out.paper, t = log_window_score(run, window, w, job.variants)
        out.timings.update(t)
    elif run.kind == "scene3d" and w == 0:
        from gradedge.experiments.pipeline.three_d_run import ThreeDScorer, three_d_config

        scorer = ThreeDScorer(three_d_config(run), None, e.features.side, e.features.gaps)
        scorer.add(window)
        out.paper = scorer.finish()
    if job.protocol is not None:
        t = time.perf_counter()
        out.features, out.views = window_views(window, e.detector, e.seed, e.features.side, e.features.gaps)
        for eps in job.protocol.eps_m:
            out.chosen[eps] = protocol.window_selections(out.views, eps, job.protocol.counts)
            for v in out.views:  # the reference path's full lists: made again for the cells, one ε at a time
                v.forget_neighbours(eps)
        out.timings["protocol_detect_s"] = time.perf_counter() - t
    return out


def window_outcome(work: WindowWork) -> WindowOutcome:
    """Task: what this process needs of ``work`` (:class:`WindowOutcome`)."""
    from gradedge.experiments.pipeline.three_d_run import ThreeDResult
    from gradedge.experiments.scoring import protocol

    paper = work.paper
    if isinstance(paper, ThreeDResult):
        paper = dataclasses.replace(paper, sweeps=[])
    features = None if work.features is None else [dataclasses.replace(ff, frame=None) for ff in work.features]
    same = {eps: protocol.selects_all(chosen) for eps, chosen in work.chosen.items()}
    return WindowOutcome(work.index, paper, features, same, dict(work.timings))


def window_table(work: WindowWork, first: dict, draws: int, seed: list) -> tuple[dict, float]:
    """Task: ``({(eps, key): WindowCell}, seconds)``, the window's protocol cells at every
    ε and key (``first[eps]``: :func:`~gradedge.experiments.scoring.protocol.table_keys`'s
    ``first`` at ``eps``; module docstring, 2)."""
    from gradedge.experiments.scoring import protocol

    t = time.perf_counter()
    cells = {}
    for eps, keys in first.items():
        got = protocol.window_cells(work.views, work.index, eps, draws, seed, work.chosen[eps], keys)
        cells.update({(eps, key): cell for key, cell in got.items()})
    return cells, time.perf_counter() - t


def run_windows(client, config, source, scene, windows, settings, variants: bool, progress=None):
    """``(paper, protocol, timings)`` of a run on ``client``'s cluster (module docstring):
    what :func:`~gradedge.experiments.pipeline.experiment.run_experiment` computes, from
    its ``source`` (``windows``: a scene's, made already; None: a log's, read here as the
    tasks run) and protocol ``settings`` (None: not scored)."""
    from gradedge.experiments.pipeline.run import PROTOCOL_STREAM, ProtocolRun
    from gradedge.experiments.scoring import protocol

    kind, e = config.kind, config.experiment
    job = WindowJob(config, variants, settings)
    remote = kind != "scene" or settings is not None  # a 2-D scene's paper score runs here
    held, works, outcomes, kept = [], [], [], []
    timings: dict = {}
    try:
        for w, window in enumerate(source.windows() if windows is None else windows):
            if settings is not None or w == 0:  # the frames the protocol's features keep, window 0's of a scene
                kept.append(window)
            if not remote:
                continue
            [data] = client.scatter([shippable(window)], hash=False)
            work = client.submit(window_work, job, data, w, pure=False)
            data.release()  # the cluster keeps it for its task, and drops it after
            works.append(work)
            outcomes.append(client.submit(window_outcome, work, pure=False))
            held += [work, outcomes[-1]]
        got = client.gather(outcomes)
        tables = []
        if settings is not None:
            seed = [e.seed, PROTOCOL_STREAM]
            keys, first = {}, {}
            for eps in settings.eps_m:
                keys[eps], first[eps] = protocol.table_keys([o.same[eps] for o in got], settings.counts)
            tables = [client.submit(window_table, work, first, settings.draws, seed, pure=False) for work in works]
            held += tables
        if kind == "scene":  # here, while the workers score the protocol's cells
            from gradedge.experiments.pipeline.scene_run import score_scene

            paper = score_scene(e, scene, kept[0].frames, source.truth_visible, progress=progress)
        elif kind == "scene3d":
            paper = got[0].paper
            paper.scene, paper.sweeps = scene, [f.sweep for f in kept[0].frames]
        else:
            from gradedge.experiments.pipeline.log_run import LogScorer

            scorer = LogScorer(config, source, variants)
            for o in got:
                scorer.add_scored(o.paper, o.timings)
            paper = scorer.finish()
        result = None
        if settings is not None:
            t = time.perf_counter()
            proto = ProtocolRun(source, e.detector, settings, e.seed, e.features.side, e.features.gaps)
            for o, window in zip(got, kept):
                proto.features.append([dataclasses.replace(ff, frame=f) for ff, f in zip(o.features, window.frames)])
                proto.timings["detect_s"] += o.timings["protocol_detect_s"]
            cells = client.gather(tables)
            score = protocol.ProtocolScore(tuple(settings.eps_m), tuple(settings.counts),
                                           poses=[[f.pose for f in win.frames] for win in kept])
            for eps in settings.eps_m:
                table_cells = {key: [c[(eps, key)] for c, _ in cells] for key in first[eps]}
                protocol.table_rows(score, eps, keys[eps], first[eps], table_cells, seed, settings.bootstrap)
            result = proto.finish(score)
            result.timings["cells_s"] = sum(s for _, s in cells)  # summed over the workers
            timings["protocol_s"] = time.perf_counter() - t
    finally:
        for f in held:
            f.release()
    return paper, result, timings
