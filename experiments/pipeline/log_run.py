"""Section 5's repeatability experiment on a real trajectory.

Windows of ``window`` (default 5) scans are chosen along the path
(:mod:`gradedge.experiments.sources.log_windows`); in each, the same feature placement, free edges,
association, chance draws and gain as a simulated run — one window each, through
:func:`gradedge.experiments.scoring.window.score_window` — and the counts aggregated over windows
by :func:`gradedge.experiments.scoring.metrics.score_metrics` (means, chance levels with intervals,
``spread``).  The log is streamed scan by scan, never loaded whole.

Randomness and determinism
--------------------------
The chance draws of window ``w`` come from ``numpy.random.default_rng([seed, 1000,
w, k])`` (``k`` as in :mod:`gradedge.experiments.scoring`), the ``random`` control of log
scan ``s`` from ``[seed, 2000, s]``.  ``metrics.json`` holds no timings, so the same
log, options and seed give the same bytes.

Noise
-----
Real logs record no per-reading variance.  With ``range_sigma = "auto"`` (the
default) σ is estimated from the log first (:meth:`ReadOptions.resolve`) and used
for every reading; ``metrics.json`` records it under ``noise``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

import gradedge as ge
from gradedge.experiments.config import ExperimentConfig
from gradedge.experiments.pipeline.log_detection import noise_metrics
from gradedge.experiments.run_config import RunConfig
from gradedge.experiments.scoring.metrics import score_metrics, spread_stats
from gradedge.experiments.sources.log_config import ReadOptions
from gradedge.experiments.scoring.window import WindowScore, detector_kwargs, scan_features, score_window

__all__ = ["LogRepeatabilityResult", "LogScorer", "log_window_score", "run_log_repeatability", "CHANCE_STREAM"]

CHANCE_STREAM = 1000


@dataclass(eq=False)
class LogRepeatabilityResult:
    """Everything a real-data repeatability run produced; :meth:`metrics` is saved.

    ``windows`` are :class:`~gradedge.experiments.scoring.window.WindowScore`; ``travel`` maps a
    chain scan's log index to its travel from the first posed scan (m);
    ``read_used`` the read options with the range noise resolved (``config`` keeps
    what was asked, e.g. ``auto``).
    """

    config: RunConfig
    stats: object  # gradedge.io.ReadStats
    windows: list
    trajectory: np.ndarray  # (n, 3) robot poses of every posed scan read
    trajectory_index: np.ndarray  # (n,) their log indices
    chain: list  # log indices of the chain scans
    travel: dict
    read_used: ReadOptions
    stopped_early: bool = False
    noise_estimate: dict | None = None
    timings: dict = field(default_factory=dict)

    @property
    def experiment(self) -> ExperimentConfig:
        return self.config.experiment

    def best_window(self, radius=None) -> WindowScore:
        """The window with the most all-pose groups at ``radius`` (the first on ties)."""
        radius = self.experiment.radius if radius is None else radius
        return max(self.windows, key=lambda w: (w.association(radius).repeated_all, -w.index))

    def metrics(self) -> dict:
        """The JSON-ready summary: the simulated run's scoring keys as means over
        windows (:func:`gradedge.experiments.scoring.metrics.score_metrics`), the windows, the read
        stats and the noise model."""
        cfg = self.experiment
        n_feat = np.array([[len(s.features) for s in w.scans] for w in self.windows], dtype=np.float64)
        n_free = np.array([[int(s.free.sum()) for s in w.scans] for w in self.windows], dtype=np.float64)
        n_grad = np.array([[int((~np.isin(s.features.kind, ge.STREAM_KINDS)).sum()) for s in w.scans] for w in self.windows],
                          dtype=np.float64)
        return {
            "source": self.config.log,
            "format": self.stats.format,
            "detector": cfg.detector.name,
            "detector_config": cfg.detector.kwargs(),
            "features_config": {"side": cfg.features.side, "gaps": cfg.features.gaps},
            "seed": cfg.seed,
            "windows_config": {**self.config.windows.to_dict(), "rule": self.config.windows.describe()},
            "windows": [[s.scan_id for s in w.scans] for w in self.windows],
            "chain_scans": len(self.chain),
            "stopped_early": self.stopped_early,
            "n_poses": self.config.windows.window,
            "radius_m": cfg.radius,
            "features_per_pose": n_feat.mean(axis=0).tolist(),
            "free_features_per_pose": n_free.mean(axis=0).tolist(),
            "gradient_features_per_pose": n_grad.mean(axis=0).tolist(),
            "features_per_scan": spread_stats(n_feat.ravel().tolist()),
            **score_metrics(self.windows, cfg.radius),
            "noise": noise_metrics(self.read_used, self.noise_estimate),
            "read": self.stats.to_dict(),
        }


def run_log_repeatability(path, config: ExperimentConfig | RunConfig | None = None,
                          read: ReadOptions | None = None, *, spacing: float | None = None,
                          window: int | None = None, stride: int | None = None, max_windows: int | None = None,
                          variants: bool = False, progress=None):
    """Section 5's repeatability experiment over windows of a real log (module docstring):
    the log kind of :func:`gradedge.experiments.pipeline.experiment.run_experiment`, whose
    :class:`~gradedge.experiments.pipeline.experiment.ExperimentResult` it returns (a
    :class:`LogRepeatabilityResult`'s attributes, and the protocol's metrics).

    Parameters
    ----------
    path : path
        CARMEN log or ROS bag whose scans have poses.
    config : ExperimentConfig or RunConfig, optional
        Seed, radii, chance draws, detector and feature placement (the scene and ladar
        of an ExperimentConfig are unused).  A RunConfig brings read options and
        window settings too; the keyword arguments override them.
    read : ReadOptions, optional
    spacing, window, stride, max_windows
        :class:`~gradedge.experiments.sources.log_config.WindowConfig` fields (defaults 1 m, 5 scans,
        non-overlapping, all).
    variants : bool
        Also score the other side and the detector's own features only (as the simulated run
        always does); off by default: their chance draws double the run time.
    progress : callable, optional
        Called as ``progress(scans=1)`` for each scan read and ``progress(windows=1)``
        for each window scored.

    Raises
    ------
    ValueError
        A scan without a pose, a log too short for one window, or a
        :class:`~gradedge.io.LogError` of the reader.
    """
    from gradedge.experiments.pipeline.experiment import run_experiment

    run = config if isinstance(config, RunConfig) else RunConfig(experiment=config or ExperimentConfig())
    run = run.replace(log=str(path),
                      windows={"spacing": spacing, "window": window, "stride": stride, "max_windows": max_windows})
    if read is not None:
        run = dataclasses.replace(run, read=read)
    return run_experiment(run, progress=progress, variants=variants)


def log_window_score(run: RunConfig, window, w: int, variants: bool = False, scored: dict | None = None):
    """``(score, timings)``: window ``w`` (a :class:`~gradedge.experiments.sources.frames.Window`
    of a log) scored (:func:`~gradedge.experiments.scoring.window.score_window`, chance
    draws from ``[seed, CHANCE_STREAM, w]``), each chain scan detected with its own seed
    (:func:`~gradedge.experiments.scoring.window.detector_kwargs`) unless ``scored``
    (frame index -> ScanFeatures, updated here) has it already; ``timings`` the
    seconds of the detection (``detect_s``) and the scoring (``score_s``)."""
    cfg = run.experiment
    scored = {} if scored is None else scored
    t1 = time.perf_counter()
    scans = []
    for f in window.frames:
        if f.index not in scored:
            scan = f.rings[0]
            kw = detector_kwargs(cfg.detector, cfg.seed, f.index)
            detection = ge.detect_scan(scan, detector=cfg.detector.name, **kw)
            scored[f.index] = scan_features(scan, detection, cfg.features.side, cfg.features.gaps, variants, f.index)
        scans.append(scored[f.index])
    t2 = time.perf_counter()
    ws = score_window(scans, cfg.radii, [cfg.seed, CHANCE_STREAM, w], cfg.chance_draws, index=w)
    return ws, {"detect_s": t2 - t1, "score_s": time.perf_counter() - t2}


class LogScorer:
    """Scores a :class:`~gradedge.experiments.sources.frames.LogSource`'s windows as they
    come (:meth:`add`), then the run (:meth:`finish`); each chain scan is detected once,
    however many windows it is in."""

    def __init__(self, run: RunConfig, source, variants: bool = False):
        self.run, self.source, self.variants = run, source, variants
        self.windows: list[WindowScore] = []
        self.timings = {"estimate_noise_s": 0.0, "detect_s": 0.0, "score_s": 0.0}
        self._scored: dict = {}  # frame index -> ScanFeatures, for the windows still to come

    def add(self, window) -> None:
        ws, timings = log_window_score(self.run, window, len(self.windows), self.variants, self._scored)
        self.add_scored(ws, timings)
        keep = {f.index for f in window.frames[self.run.windows.stride:]}
        self._scored = {k: v for k, v in self._scored.items() if k in keep}

    def add_scored(self, window: WindowScore, timings: dict) -> None:
        """Add a window scored elsewhere (:func:`log_window_score`, on a cluster's worker:
        :mod:`gradedge.experiments.pipeline.window_tasks`), the next in the log's order, with
        the seconds it took (``detect_s``, ``score_s``)."""
        if window.index != len(self.windows):
            raise ValueError(f"window {window.index} added as window {len(self.windows)}: windows come in order")
        self.windows.append(window)
        for k in ("detect_s", "score_s"):
            self.timings[k] += timings[k]

    def finish(self) -> LogRepeatabilityResult:
        src = self.source
        return LogRepeatabilityResult(self.run, src.stats, self.windows, src.trajectory, src.trajectory_index,
                                      src.chain, src.travel, src.read_used, src.stopped_early, src.noise_estimate,
                                      self.timings)
