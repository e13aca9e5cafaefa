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
import gradedge.io as gio
from gradedge.experiments.config import ExperimentConfig
from gradedge.experiments.sources.log_config import LogRunConfig, ReadOptions
from gradedge.experiments.pipeline.log_detection import noise_metrics
from gradedge.experiments.sources.log_windows import Chain, scan_index
from gradedge.experiments.scoring.metrics import score_metrics, spread_stats
from gradedge.experiments.scoring.window import WindowScore, detector_kwargs, scan_features, score_window

__all__ = ["no_window_reason", "LogRepeatabilityResult", "run_log_repeatability", "CHANCE_STREAM"]

CHANCE_STREAM = 1000


@dataclass(eq=False)
class LogRepeatabilityResult:
    """Everything a real-data repeatability run produced; :meth:`metrics` is saved.

    ``windows`` are :class:`~gradedge.experiments.scoring.window.WindowScore`; ``travel`` maps a
    chain scan's log index to its travel from the first posed scan (m);
    ``read_used`` the read options with the range noise resolved (``config`` keeps
    what was asked, e.g. ``auto``).
    """

    config: LogRunConfig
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


def no_window_reason(path, n_scans: int, travel: float, wcfg, stats) -> str:
    """Why a log gives no window, naming the cause and the fix that fits it: poses that
    never move because their stamps repeat (a writer's bug: the poses at a stamp already
    seen are ignored, ``read.ignored``), poses that never move, scans outside the poses'
    time range (``read.dropped``), or too little travel for the spacing."""
    repeated = sum(n for key, n in (stats.ignored or {}).items() if "repeated stamp" in key)
    head = f"{path}: {n_scans} scans over {travel:.2f} m of travel give no window of {wcfg.window} scans"
    if travel < 1e-9 and repeated:
        return (f"{head}: the poses never move because their stamps repeat — {repeated} poses at a stamp already "
                f"seen were ignored (read.ignored); the log's pose stamps are broken: fix them where it was written")
    if travel < 1e-9:
        return f"{head}: the poses never move (a robot standing still); repeatability needs scans from other places"
    if stats.dropped and n_scans < wcfg.window:
        return (f"{head}: {stats.dropped} scans fell outside the poses' time range and were left out "
                f"(read.dropped); check the pose topic (--pose-topic) and the stamps")
    return (f"{head} >= {wcfg.spacing:g} m apart (needs >= {(wcfg.window - 1) * wcfg.spacing:g} m of travel); "
            f"lower --spacing or --window")


def run_log_repeatability(path, config: ExperimentConfig | LogRunConfig | None = None,
                          read: ReadOptions | None = None, *, spacing: float | None = None,
                          window: int | None = None, stride: int | None = None, max_windows: int | None = None,
                          variants: bool = False, progress=None) -> LogRepeatabilityResult:
    """Section 5's repeatability experiment over windows of a real log (module docstring).

    Parameters
    ----------
    path : path
        CARMEN log or ROS bag whose scans have poses.
    config : ExperimentConfig or LogRunConfig, optional
        Seed, radii, chance draws, detector and feature placement (the scene and ladar
        of an ExperimentConfig are unused).  A LogRunConfig brings read options and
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
    run = config if isinstance(config, LogRunConfig) else LogRunConfig(experiment=config or ExperimentConfig())
    run = run.replace(log=str(path),
                      windows={"spacing": spacing, "window": window, "stride": stride, "max_windows": max_windows})
    if read is not None:
        run = dataclasses.replace(run, read=read)
    t0 = time.perf_counter()
    # config.toml keeps "auto" (the estimate is deterministic); the reader gets the model
    read_used, estimate = run.read.resolve(path)
    cfg, wcfg = run.experiment, run.windows

    timings = {"estimate_noise_s": time.perf_counter() - t0, "detect_s": 0.0, "score_s": 0.0}
    reader = read_used.open(path)
    chain_rule = Chain(wcfg.spacing)
    pending = []  # ScanFeatures of chain scans not yet consumed by every window they belong to
    chain_index: list[int] = []
    travel: dict[int, float] = {}
    windows: list[WindowScore] = []
    traj, traj_index = [], []
    stopped = False
    to_skip = 0  # chain scans between windows when stride > window
    for k, scan in enumerate(reader):
        s_index = scan_index(scan, k)
        if progress is not None:
            progress(scans=1)
        if scan.pose is None:
            note = scan.meta.get("pose_note")
            raise gio.LogError(path, None, (
                f"scan {s_index} has no pose; the repeatability experiment needs poses (CARMEN: VERTEX2 or logged "
                f"ones; bags: nav_msgs/Odometry or /tf, --pose-topic)" + (f": {note}" if note else "")))
        traj.append(scan.pose)
        traj_index.append(s_index)
        if not chain_rule.offer(scan.pose[:2]):
            continue
        chain_index.append(s_index)
        if to_skip:
            to_skip -= 1
            continue
        t1 = time.perf_counter()
        detection = ge.detect_scan(scan, detector=cfg.detector.name, **detector_kwargs(cfg.detector, cfg.seed, s_index))
        timings["detect_s"] += time.perf_counter() - t1
        travel[s_index] = chain_rule.travel
        pending.append(scan_features(scan, detection, cfg.features.side, cfg.features.gaps, variants, s_index))
        if len(pending) < wcfg.window:
            continue
        # a full window: score it, then drop the chain scans no later window uses
        t1 = time.perf_counter()
        w = len(windows)
        windows.append(score_window(pending[:wcfg.window], cfg.radii, [cfg.seed, CHANCE_STREAM, w], cfg.chance_draws,
                                    index=w))
        timings["score_s"] += time.perf_counter() - t1
        pending = pending[wcfg.stride:]
        to_skip = max(0, wcfg.stride - wcfg.window)
        if progress is not None:
            progress(windows=1)
        if wcfg.max_windows is not None and len(windows) >= wcfg.max_windows:
            stopped = True
            break
    if not windows:
        raise ValueError(no_window_reason(path, len(traj), chain_rule.travel, wcfg, reader.stats))
    timings["total_s"] = time.perf_counter() - t0
    return LogRepeatabilityResult(run, reader.stats, windows, np.array(traj, dtype=np.float64),
                                  np.array(traj_index, dtype=np.int64), chain_index, travel, read_used, stopped,
                                  estimate, timings)
