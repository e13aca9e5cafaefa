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
from gradedge.experiments.sources.simulated import simulate_scans

__all__ = ["PoseRun", "RepeatabilityResult", "RunListener", "run_repeatability", "CHANCE_STREAM"]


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


class RunListener:
    """Told of the parts of a :func:`run_repeatability` as they are computed, so that
    work on them (the figures, :class:`gradedge.experiments.viz.figure_jobs.RepeatabilityFigures`)
    can start while the rest is; the methods here do nothing.  They run in the run's
    thread, so they should only hand the data on."""

    def scan_done(self, config, scene, i: int, scan, detection, features) -> None:
        """Pose ``i``'s scan (gradedge.Scan), detection (gradedge.DetectionResult) and
        features (:class:`gradedge.experiments.scoring.features.Features`) are known; the next pose is
        simulated after this returns."""

    def truth_done(self, config, scene, truth: dict) -> None:
        """The run's truth scores are known: the ``truth`` of :meth:`RepeatabilityResult.metrics`."""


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


def run_repeatability(config: ExperimentConfig | None = None, scene=None, progress=None,
                      scans=None, visible=None, listener: RunListener | None = None) -> RepeatabilityResult:
    """Run the experiment; ``progress`` (optional) is called with a step count.

    ``scene`` may be passed already loaded (it must be the one ``config.scene`` names),
    and ``scans`` already simulated by :func:`simulate_scans` with the config's ladar
    and seed (as ``gradedge compare`` does, to give every detector the same scans),
    with ``visible`` the visibility of the scene's truth it returned (computed in a
    world of its own when not given).  ``listener`` (a :class:`RunListener`) is told
    of each scan and its features, and of the truth scores, as soon as they are known.
    """
    import time

    import gradedge.scenes as scenes
    import gradedge.sim as sim

    # the scene's resolved path and content hash, as the result's config saves them
    cfg = (config or ExperimentConfig()).pinned()
    timings = dict.fromkeys(("simulate_s", "detect_s", "associate_s", "truth_s"), 0.0)  # run.json's order
    t0 = time.perf_counter()
    scene = scene if scene is not None else scenes.load(cfg.scene)
    if len(scene.poses) < 2:
        raise ValueError(f"scene {scene.name!r} has {len(scene.poses)} vehicle pose(s); the experiment needs at least 2")
    detected = {}

    def detect(i, scan):
        # As each scan is made, so that a listener can start on pose 0 while the others are simulated.
        t1 = time.perf_counter()
        result = ge.detect_scan(scan, detector=cfg.detector.name, **detector_kwargs(cfg.detector, cfg.seed, i))
        timings["detect_s"] += time.perf_counter() - t1
        scored = scan_features(scan, result, cfg.features.side, cfg.features.gaps, scan_id=i)
        detected[i] = result, scored
        if listener is not None:
            listener.scan_done(cfg, scene, i, scan, result, scored.features)

    if scans is None:
        scans, visible = simulate_scans(scene, cfg.ladar_config(), cfg.seed, progress, visibility=True,
                                        on_scan=detect)
    elif len(scans) != len(scene.poses):
        raise ValueError(f"scans: expected one per pose of {scene.name!r} ({len(scene.poses)}), got {len(scans)}")
    else:
        for i, scan in enumerate(scans):
            detect(i, scan)
    if visible is None:
        visible = sim.scene_truth_visibility(scene, ladar=cfg.ladar_config())
    timings["simulate_s"] = time.perf_counter() - t0 - timings["detect_s"]
    log.debug(f"simulated {len(scans)} scans: {timings['simulate_s']:.3f} s")

    crease = resolvable_crease_deg(scans)  # >= CREASE_GRID_DEG[0]: every truth is a coarser one
    finest = [sim.scan_truth(scan, scene, crease_deg=CREASE_GRID_DEG[0]) for scan in scans]
    runs = []
    for i, (pose, scan) in enumerate(zip(scene.poses, scans)):
        result, scored = detected[i]
        runs.append(PoseRun(tuple(pose), scan, result, scored, coarser_truth(finest[i], crease)))

    # The truth before the association: it needs only the features, and a listener
    # can start on it (the truth curve's figure) while the chance draws run.  Neither
    # draws from the other's random streams, so the order changes no number.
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
    if listener is not None:
        listener.truth_done(cfg, scene, truth)

    t0 = time.perf_counter()
    window = score_window([r.scored for r in runs], cfg.radii, [cfg.seed, CHANCE_STREAM], cfg.chance_draws)
    if progress is not None:
        progress(3)
    timings["associate_s"] = time.perf_counter() - t0
    log.debug(f"associated, with {cfg.chance_draws} chance draws: {timings['associate_s']:.3f} s")
    assoc = window.associations[cfg.radius]
    # A group is "real" when its centre lies at one of the scene's view-independent
    # discontinuities (wall ends and corners, the enclosure's opening, ...) seen from
    # the poses it would need: every pose for an all-pose group, two for the others.
    n_poses = len(scene.poses)
    n_seen = visible.sum(axis=1) if len(scene.truth) else np.zeros(0, dtype=int)
    all_groups = real_groups(assoc.centres, scene.truth.points, n_seen == n_poses, cfg.truth_tolerance)
    two_groups = real_groups(assoc.centres, scene.truth.points, n_seen >= 2, cfg.truth_tolerance)
    groups_real = {
        "tolerance_m": cfg.truth_tolerance,
        "all_poses": all_groups.summary(assoc.sizes == n_poses),
        "at_least_two": two_groups.summary(assoc.sizes >= 2),
    }
    return RepeatabilityResult(cfg, scene, runs, window, truth, groups_real, timings, visible)
