"""One run for every source: a config in, frames from its source, scores out.

``run_experiment(config)`` is what every command runs (``repeatability`` on a scene,
a multi-beam scene or a log; ``compare`` once per detector; ``sweep`` once per
trial).  It builds the source the config names
(:class:`gradedge.experiments.sources.frames.SceneSource` with a 2-D ladar or a
multi-beam sensor, :class:`~gradedge.experiments.sources.frames.LogSource` for a
CARMEN log or a ROS bag), iterates its windows once, and hands each window to the
scorers:

* the **paper's scorer** of the source's kind — the counts of Section 5 with their
  chance levels and the simulator's truth
  (:func:`gradedge.experiments.pipeline.scene_run.score_scene`,
  :class:`gradedge.experiments.pipeline.log_run.LogScorer`,
  :class:`gradedge.experiments.pipeline.three_d_run.ThreeDScorer`), what
  ``metrics.json`` has always held;
* when asked (``protocol=``), the **per-feature protocol**
  (:mod:`gradedge.experiments.pipeline.run`), on the same windows.

Given a Dask ``client`` (``--scheduler``, ``--workers``), the windows are scored on its
cluster, window by window, with the same numbers
(:mod:`gradedge.experiments.pipeline.window_tasks`).

The result (:class:`ExperimentResult`) is computed whole before anything is drawn
or written: :func:`gradedge.experiments.pipeline.output.write_result` writes it and
draws its figures.  The computation knows nothing of figures or files.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field

__all__ = ["ExperimentResult", "run_experiment", "make_source", "shared_windows"]


@dataclass(eq=False)
class ExperimentResult:
    """A run: its config, the paper's scores of its kind and, when asked, the protocol's.

    ``paper`` is a :class:`~gradedge.experiments.pipeline.scene_run.RepeatabilityResult`
    (2-D scene), :class:`~gradedge.experiments.pipeline.log_run.LogRepeatabilityResult`
    (log) or :class:`~gradedge.experiments.pipeline.three_d_run.ThreeDResult` (3-D scene);
    ``protocol`` a :class:`gradedge.experiments.pipeline.run.RunResult` or None.  Other
    attributes are the paper result's (``result.runs``, ``result.windows``, ...), so the
    result of a run is used as the result of its kind is — ``config`` among them, the
    kind's own config (an ``ExperimentConfig`` of a 2-D scene, a ``ThreeDConfig``, a log's
    ``RunConfig``); the run's :class:`~gradedge.experiments.run_config.RunConfig` is
    ``run_config``.
    """

    run_config: object  # gradedge.experiments.run_config.RunConfig
    paper: object
    protocol: object = None
    timings: dict = field(default_factory=dict)

    @property
    def kind(self) -> str:
        return self.run_config.kind

    def __getattr__(self, name):
        # only for attributes this class does not have: the paper result's
        if name.startswith("__") or name in ("run_config", "paper", "protocol", "timings"):
            raise AttributeError(name)
        return getattr(self.paper, name)

    def metrics(self) -> dict:
        """``metrics.json`` (no timings: the same config gives the same bytes).

        With the protocol, it leads: ``repeatability`` (``headline``, ``table``, the
        windows and densities it was scored on), then ``paper_count`` (the reproduction
        of Section 5's count, labelled as such), then the paper scorer's keys, with the
        own-feature truth of a 2-D scene as ``truth.own``.  Without, the paper
        scorer's keys alone."""
        m = self.paper.metrics()
        if self.protocol is None:
            return m
        p = self.protocol.metrics()
        rep = {**p["repeatability"], "windows": p["n_windows"], "features_per_scan": p["features_per_scan"],
               "own_features_per_scan": p["own_features_per_scan"]}
        out = {"repeatability": rep, "paper_count": p["paper_count"], **m}
        if p["truth"] is not None and isinstance(m.get("truth"), dict):
            out["truth"] = {"own": p["truth"]["own"], **m["truth"]}
        return out


def make_source(config, progress=None, visibility: bool = False, scene=None, repeats: int = 1):
    """The source ``config`` (a :class:`~gradedge.experiments.run_config.RunConfig`) names,
    and its scene (None for a log): ``(source, scene)``.  ``visibility``: cast the
    per-sample visibility the protocol needs; ``scene``: the config's scene, loaded
    already; ``repeats``: a scene's noise realisations (windows)."""
    from gradedge.experiments.sources.frames import LogSource, SceneSource

    if config.kind == "log":
        return LogSource(config.log, config.read, config.windows, visibility=visibility, progress=progress), None
    import gradedge.scenes as scenes
    from gradedge.experiments.scoring.truth_curve import CREASE_GRID_DEG

    e = config.experiment
    scene = scenes.load(e.scene) if scene is None else scene
    if len(scene.poses) < 2:
        raise ValueError(f"scene {scene.name!r} has {len(scene.poses)} vehicle pose(s); the experiment needs at least 2")
    if config.kind == "scene3d":
        from gradedge.experiments.pipeline.three_d_run import ThreeDError, three_d_config

        c = three_d_config(config)
        sensor = c.sensor_config()
        if not sensor.level:
            raise ThreeDError(f"sensor {sensor.name!r} is not level (a tilted mount or a nodding head): the 3-D "
                              f"truth needs each ring to be a cone about the vertical")
        return SceneSource(scene, sensor, e.seed, repeats, backend=c.backend, visibility=visibility,
                           edge_truth_deg=c.crease_deg, progress=progress,
                           poses_per_window=config.protocol.poses_per_window), scene
    # the finest truth the run's truth curve takes; every coarser one is derived from it
    return SceneSource(scene, e.ladar_config(), e.seed, repeats, crease_deg=CREASE_GRID_DEG[0],
                       visibility=visibility, truth_visibility=True, progress=progress), scene


def _protocol_settings(config, protocol):
    """The protocol settings a run uses: ``protocol`` None takes the config's ``[protocol]``
    (None when disabled), False none, else ``protocol`` itself."""
    if protocol is None:
        return config.protocol.settings(config.experiment) if config.protocol.enabled else None
    return None if protocol is False else protocol


def shared_windows(config, progress=None, scene=None, protocol=None) -> tuple:
    """``(windows, truth_visible)``: a scene's windows made once, to be passed to
    :func:`run_experiment` (``shared=``) for several detectors (``compare``, a sweep's
    group), so that every detector sees the same scans; plain data, picklable (a sweep
    sends it to its workers).  With the protocol (``protocol`` as for
    :func:`run_experiment`) its realisations and visibility are made too.  Not for logs:
    they are streamed."""
    if config.kind == "log":
        raise ValueError("a log's windows are streamed, not shared")
    on = _protocol_settings(config, protocol) is not None
    source, _ = make_source(config.pinned(), progress, on, scene, config.protocol.repeats if on else 1)
    windows = list(source.windows())
    return windows, source.truth_visible


def _score_log_windows(source, scorer, proto) -> None:
    """Each window of a log to the paper's ``scorer`` and the protocol's ``proto`` (or None).
    With both, the paper's window is scored in a second thread (:func:`_beside`) while the
    protocol scores the same window here (the two share nothing but the window's frames, which neither
    changes, and each draws from its own generators: the numbers do not depend on it),
    so that one's Python parts run while the other's compiled search or matching does."""
    with _beside(proto) as pool:
        for window in source.windows():
            if pool is None:
                scorer.add(window)
                if proto is not None:
                    proto.add(window)
                continue
            paper = pool.submit(scorer.add, window)
            try:
                proto.add(window)
            finally:
                paper.result()  # the paper's exception, if any, raised here; windows in order


@contextlib.contextmanager
def _beside(proto):
    """The thread the paper's scoring runs in beside the protocol's (``proto``), or None
    (no protocol, or one usable CPU: :func:`~gradedge.experiments.scoring.assoc_dispatch.batch_threads`)."""
    from concurrent.futures import ThreadPoolExecutor

    from gradedge.experiments.scoring.assoc_dispatch import batch_threads

    if proto is None or batch_threads() < 2:
        yield None
        return
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="gradedge-paper") as pool:
        yield pool


class _Made:
    """A source's windows as they are made, with the seconds spent making them (``seconds``:
    from ``t0`` to the first window, then inside the source between windows)."""

    def __init__(self, source, t0: float):
        self.source, self.seconds, self._t0 = source, 0.0, t0

    def __iter__(self):
        it, t = iter(self.source.windows()), self._t0
        try:
            for window in it:
                self.seconds += time.perf_counter() - t
                yield window
                t = time.perf_counter()
            self.seconds += time.perf_counter() - t
        finally:  # a run that stops early (an error, no protocol) closes the source's world now
            close = getattr(it, "close", None)
            if close is not None:
                close()


class _Shared:
    """What a run on shared windows knows of their source (its kind, dimension and name)."""

    kind = "scene"

    def __init__(self, windows, truth_visible, dimension, name):
        self.truth_visible, self.dimension, self.name = truth_visible, dimension, name
        self._windows = windows

    def windows(self):
        return iter(self._windows)


def run_experiment(config, *, progress=None, shared=None, variants: bool = False, protocol=None,
                   scene=None, client=None) -> ExperimentResult:
    """Run ``config`` (a :class:`~gradedge.experiments.run_config.RunConfig`, or an
    :class:`~gradedge.experiments.config.ExperimentConfig` for a 2-D scene; module docstring).

    Parameters
    ----------
    progress : callable, optional
        A scene run calls ``progress(n)`` with step counts (one per pose, then 3 when
        scored); a log run ``progress(scans=1)`` per scan read and ``progress(windows=1)``
        per window.
    shared : tuple, optional
        :func:`shared_windows` of the same scene, sensor and seed (its detector and
        scoring may differ): the scans are not made again.
    variants : bool
        A log run also scores the far side and the detector's own features only (a
        scene run always does).
    protocol : gradedge.experiments.pipeline.run.ProtocolSettings or False, optional
        The per-feature protocol's settings; None (the default): the config's
        ``[protocol]`` table (off when it is disabled); False: not scored.
    scene : gradedge.scenes.Scene, optional
        The config's scene, loaded already (it must be the one the config names).
    client : distributed.Client, optional
        Score the windows on its Dask cluster
        (:func:`gradedge.experiments.pipeline.window_tasks.run_windows`): the same
        result, number for number, as in this process.
    """
    from gradedge.experiments.config import ExperimentConfig
    from gradedge.experiments.run_config import RunConfig

    if isinstance(config, ExperimentConfig):  # a 2-D scene run's config alone
        config = RunConfig(config)
    config = config.pinned().check()
    protocol = _protocol_settings(config, protocol)
    timings: dict = {}
    t0 = time.perf_counter()
    if shared is not None:
        import gradedge.scenes as scenes

        scene = scenes.load(config.experiment.scene) if scene is None else scene
        windows = list(shared[0])
        source = _Shared(windows, shared[1], config.dimension, scene.name)
    else:
        source, scene = make_source(config, progress, visibility=protocol is not None, scene=scene,
                                    repeats=config.protocol.repeats if protocol is not None else 1)
        # a scene's windows are made as they are scored here (a window's scans go once its
        # cells are made); a cluster is sent them all
        windows = list(source.windows()) if config.kind != "log" and client is not None else None
    if client is not None:
        from gradedge.experiments.pipeline.window_tasks import run_windows

        t1 = time.perf_counter()
        paper, protocol_result, timings = run_windows(client, config, source, scene, windows, protocol, variants,
                                                      progress)
        if config.kind == "log":
            paper.timings["estimate_noise_s"] = source.estimate_s
            paper.timings["total_s"] = time.perf_counter() - t0
        else:
            paper.timings = {"simulate_s": t1 - t0, **paper.timings}
        return ExperimentResult(config, paper, protocol_result, timings)
    proto = None
    if protocol is not None:
        from gradedge.experiments.pipeline.run import ProtocolRun

        e = config.experiment
        proto = ProtocolRun(source, e.detector, protocol, e.seed, e.features.side, e.features.gaps)
    try:
        if config.kind == "log":
            from gradedge.experiments.pipeline.log_run import LogScorer

            scorer = LogScorer(config, source, variants)
            t1 = time.perf_counter()
            _score_log_windows(source, scorer, proto)
            paper = scorer.finish()
            paper.timings["estimate_noise_s"] = source.estimate_s
            paper.timings["total_s"] = time.perf_counter() - t0
        elif config.kind == "scene3d":
            from gradedge.experiments.pipeline.three_d_run import ThreeDScorer, three_d_config

            scorer = ThreeDScorer(three_d_config(config), scene, config.experiment.features.side,
                                  config.experiment.features.gaps)
            def paper_of(window):  # the paper's counts: realisation 0
                scorer.add(window)
                return scorer.finish()

            made = _Made(source, t0)
            with _beside(proto) as pool:
                for w, window in enumerate(made):
                    if w == 0:  # scored beside the protocol's windows where there is a second core
                        paper = paper_of(window) if pool is None else pool.submit(paper_of, window)
                    if proto is None:
                        break  # no protocol: window 0 is the run (the source stops making windows)
                    proto.add(window)
                    if pool is not None and paper.done():
                        paper.result()  # the paper's error, if any, now rather than after every window
                paper = paper if pool is None else paper.result()
            paper.timings = {"simulate_s": made.seconds, **paper.timings}
        else:
            from gradedge.experiments.pipeline.scene_run import score_scene

            made = _Made(source, t0)
            for w, window in enumerate(made):
                if w == 0:  # the paper's counts: realisation 0, against the scene's truth
                    paper = score_scene(config.experiment, scene, window.frames, source.truth_visible,
                                        progress=progress)
                if proto is None:
                    break
                proto.add(window)
            paper.timings["simulate_s"] = made.seconds
        protocol_result = None
        if proto is not None:
            protocol_result = proto.finish()
            timings["protocol_s"] = proto.timings["score_s"]  # its cells as the windows came, then the summary
    finally:
        if proto is not None:
            proto.close()  # the table's matching thread, however the run ended
    return ExperimentResult(config, paper, protocol_result, timings)
