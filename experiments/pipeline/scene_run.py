"""The multi-position repeatability experiment of Section 5 (Figs. 11–12), simulated.

For each vehicle pose of a scene: one full sweep, the detector run on-line over it,
each break placed in the world (:mod:`gradedge.experiments.scoring.features`).  The poses form one
window of :mod:`gradedge.experiments.scoring`, the pipeline a real log's windows go through
too: association within each radius (footnote 5: 1 m), the free edges of the
``null`` detector, the gain over them, the chance levels with their intervals.  On
top, the simulator's truth: features scored against the true discontinuities each
scan sees (:func:`gradedge.experiments.scoring.truth_match.match_to_truth`), and the repeated groups
against the scene's view-independent edges.

Three placements are always scored: the configured one, the other side, and
the detector's own features only (no gap/resume).  The experiment is deterministic: the scan of pose ``i``
draws from ``default_rng([seed, i])``, the chance draws from
``default_rng([seed, 1000, k])`` (:func:`gradedge.experiments.scoring.window.score_window`) and the
``random`` control of pose ``i`` from ``[seed, 2000, i]``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

import gradedge as ge
from gradedge.experiments.config import ExperimentConfig
from gradedge.experiments.scoring.association import Association
from gradedge.experiments.scoring.features import Features
from gradedge.experiments.scoring.metrics import score_metrics
from gradedge.experiments.scoring.truth_curve import CREASE_GRID_DEG, coarser_truth, resolvable_crease_deg, \
    scene_truth_summary, truth_curve, truth_prf
from gradedge.experiments.scoring.truth_match import real_groups
from gradedge.experiments.scoring.window import ScanFeatures, WindowScore, detector_kwargs, scan_features, score_window

__all__ = ["PoseRun", "RepeatabilityResult", "run_repeatability", "score_scene", "CHANCE_STREAM"]


CHANCE_STREAM = 1000

log = logging.getLogger(__name__)


@dataclass(eq=False)
class PoseRun:
    """One pose: its scan, the detector's result, what the scorer sees and the scan's truth."""

    pose: tuple
    scan: ge.Scan
    detection: ge.DetectionResult
    scored: ScanFeatures
    truth: object  # gradedge.sim.ScanTruth

    @property
    def features(self) -> Features:
        return self.scored.features

    @property
    def truth_labels(self):
        """(m,) str per feature: "<view>:<class>:<kind>" of the true discontinuity it
        matched within the tolerance, or "none"."""
        return self.scored.truth_labels


@dataclass(eq=False)
class RepeatabilityResult:
    """Everything a repeatability run produced; :meth:`metrics` is what gets saved."""

    config: ExperimentConfig
    scene: object  # gradedge.scenes.Scene
    runs: list
    window: WindowScore
    truth: dict
    groups_real: dict
    timings: dict = field(default_factory=dict)
    #: (t, P) bool: which of the scene's view-independent edges each pose sees
    visible: np.ndarray | None = None

    def association(self, radius=None) -> Association:
        return self.window.associations[self.config.radius if radius is None else radius]

    def metrics(self) -> dict:
        """The JSON-ready summary (no timings: the same config gives the same bytes)."""
        cfg = self.config
        return {
            "scene": self.scene.name,
            "detector": cfg.detector.name,
            "detector_config": cfg.detector.kwargs(),
            "features_config": {"side": cfg.features.side, "gaps": cfg.features.gaps},
            "seed": cfg.seed,
            "poses": [list(map(float, p)) for p in self.scene.poses],
            "n_poses": len(self.runs),
            "radius_m": cfg.radius,
            "features_per_pose": [len(r.features) for r in self.runs],
            "free_features_per_pose": [int(r.scored.free.sum()) for r in self.runs],
            "gradient_features_per_pose": [int((~np.isin(r.features.kind, ge.STREAM_KINDS)).sum()) for r in self.runs],
            **score_metrics([self.window], cfg.radius),
            "truth": self.truth,
            "repeated_groups_at_true_discontinuities": self.groups_real,
            "noise": self.runs[0].scan.meta.get("noise") if self.runs else None,
        }


def run_repeatability(config: ExperimentConfig | None = None, progress=None):
    """The experiment on ``config``'s scene with its 2-D ladar: the scene kind of
    :func:`gradedge.experiments.pipeline.experiment.run_experiment`, whose
    :class:`~gradedge.experiments.pipeline.experiment.ExperimentResult` it returns (the
    attributes of a :class:`RepeatabilityResult`, and the protocol's metrics); ``progress``
    (optional) is called with a step count (one per pose and realisation, then 3)."""
    from gradedge.experiments.pipeline.experiment import run_experiment
    from gradedge.experiments.run_config import RunConfig

    return run_experiment(RunConfig(experiment=config or ExperimentConfig()), progress=progress)


def score_scene(config: ExperimentConfig, scene, frames, visible, detect_s: float = 0.0,
                progress=None) -> RepeatabilityResult:
    """Score one window of a 2-D scene (module docstring): ``frames`` one per pose
    (:class:`gradedge.experiments.sources.frames.Frame`, realisation 0 of a
    :class:`~gradedge.experiments.sources.frames.SceneSource` with the config's ladar and
    seed), ``visible`` the (t, P) visibility of the scene's truth points
    (:attr:`SceneSource.truth_visible`).  ``config`` is pinned already."""
    import time

    import gradedge.sim as sim

    cfg = config
    if len(frames) != len(scene.poses):
        raise ValueError(f"frames: expected one per pose of {scene.name!r} ({len(scene.poses)}), got {len(frames)}")
    timings = dict.fromkeys(("simulate_s", "detect_s", "associate_s", "truth_s"), 0.0)  # run.json's order
    scans = [f.rings[0] for f in frames]
    detected = {}
    for i, scan in enumerate(scans):
        t1 = time.perf_counter()
        result = ge.detect_scan(scan, detector=cfg.detector.name, **detector_kwargs(cfg.detector, cfg.seed, i))
        timings["detect_s"] += time.perf_counter() - t1
        detected[i] = result, scan_features(scan, result, cfg.features.side, cfg.features.gaps, scan_id=i)

    crease = resolvable_crease_deg(scans)  # >= CREASE_GRID_DEG[0]: every truth is a coarser one
    # the source's truth is at its finest crease angle (CREASE_GRID_DEG[0])
    finest = [f.truth[0] if f.truth is not None else sim.scan_truth(scan, scene, crease_deg=CREASE_GRID_DEG[0])
              for f, scan in zip(frames, scans)]
    runs = []
    for i, (pose, scan) in enumerate(zip(scene.poses, scans)):
        result, scored = detected[i]
        runs.append(PoseRun(tuple(pose), scan, result, scored, coarser_truth(finest[i], crease)))

    t0 = time.perf_counter()
    truth, labels = truth_prf(runs, [r.truth for r in runs], cfg.truth_tolerance, cfg.features.side)
    for run, lab in zip(runs, labels):
        run.scored.truth_labels = lab
    truth = {"crease_deg": crease, "crease_rule": "arctan(3 sqrt(6) sigma / (r gamma)) at the median range and "
             "sigma of the valid samples (experiments.repeatability.resolvable_crease_deg)", **truth,
             **scene_truth_summary(scene, runs, visible, cfg.truth_tolerance), "curve": truth_curve(runs, finest,
                                                                                              cfg.features.side)}
    timings["truth_s"] = time.perf_counter() - t0
    log.debug(f"detected and scored against the truth: detect {timings['detect_s']:.3f} s, truth {timings['truth_s']:.3f} s")

    t0 = time.perf_counter()
    window = score_window([r.scored for r in runs], cfg.radii, [cfg.seed, CHANCE_STREAM], cfg.chance_draws)
    if progress is not None:
        progress(3)
    timings["associate_s"] = time.perf_counter() - t0
    log.debug(f"associated, with {cfg.chance_draws} chance draws: {timings['associate_s']:.3f} s")
    assoc = window.associations[cfg.radius]
    # A group is "real" when its centre lies at one of the scene's view-independent
    # discontinuities (wall ends and corners, the enclosure's opening, ...) seen from
    # every pose, as an all-pose group needs.
    n_poses = len(scene.poses)
    n_seen = visible.sum(axis=1) if len(scene.truth) else np.zeros(0, dtype=int)
    all_groups = real_groups(assoc.centres, scene.truth.points, n_seen == n_poses, cfg.truth_tolerance)
    groups_real = {"tolerance_m": cfg.truth_tolerance, "all_poses": all_groups.summary(assoc.sizes == n_poses)}
    return RepeatabilityResult(cfg, scene, runs, window, truth, groups_real, timings, visible)
