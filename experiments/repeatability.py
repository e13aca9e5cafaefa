"""The multi-position repeatability experiment of Section 5 (Figs. 11–12), simulated.

For each vehicle pose of a scene: one full sweep, the detector run on-line over it,
each break placed in the world (:mod:`experiments.features`).  The poses form one
window of :mod:`experiments.scoring`, the pipeline a real log's windows go through
too: association within each radius (footnote 5: 1 m), the free edges of the
``null`` detector, the gain over them, the chance levels with their intervals.  On
top, the simulator's truth: features scored against the true discontinuities each
scan sees (:func:`experiments.truth.match_to_truth`), and the repeated groups
against the scene's view-independent edges.

Three placements are always scored: the configured one, the other side, and
gradient events only.  The experiment is deterministic: the scan of pose ``i``
draws from ``default_rng([seed, i])``, the chance draws from
``default_rng([seed, 1000, k])`` (:func:`experiments.scoring.score_window`) and the
``random`` control of pose ``i`` from ``[seed, 2000, i]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import gradedge as ge
from experiments.association import Association
from experiments.config import ExperimentConfig
from experiments.features import Features, features_from_events
from experiments.scoring import COUNT_KEYS, ScanFeatures, WindowScore, detector_kwargs, scan_features, \
    score_metrics, score_window
from experiments.truth import match_to_truth, prf, real_groups

__all__ = ["Features", "PoseRun", "RepeatabilityResult", "features_from_events", "run_repeatability",
           "simulate_scans", "COUNT_KEYS"]

CHANCE_STREAM = 1000


@dataclass(eq=False)
class PoseRun:
    """One pose: its scan, the detector's result, what the scorer sees and the scan's truth."""

    pose: tuple
    scan: ge.Scan
    detection: ge.DetectionResult
    scored: ScanFeatures
    truth: object  # sim.ScanTruth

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
    scene: object  # scenes.Scene
    runs: list
    window: WindowScore
    truth: dict
    groups_real: dict
    timings: dict = field(default_factory=dict)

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
            "gradient_features_per_pose": [int((r.features.kind == "gradient").sum()) for r in self.runs],
            **score_metrics([self.window], cfg.radius),
            "truth": self.truth,
            "repeated_groups_at_true_discontinuities": self.groups_real,
            "noise": self.runs[0].scan.meta.get("noise") if self.runs else None,
        }


def simulate_scans(scene, ladar_config, seed: int, progress=None) -> list:
    """One sweep per pose of ``scene``; pose ``i`` draws from ``default_rng([seed, i])``."""
    import sim

    ladar = sim.Ladar(ladar_config)
    scans = []
    with sim.World(scene) as world:
        for i, pose in enumerate(scene.poses):
            scans.append(ladar.scan(world, pose, np.random.default_rng([seed, i])))
            if progress is not None:
                progress(1)
    return scans


def _truth_metrics(runs, cfg) -> dict:
    """Precision/recall per pose summed over poses, with view and class splits.

    A jump appears in the per-scan truth on both sides; only the side features are
    placed on is kept, so that one jump is one true discontinuity.
    """
    totals: dict = {}

    def add(into, metrics):
        for key in ("n_features", "n_truth", "matched"):
            into[key] = into.get(key, 0) + int(metrics[key])

    for run in runs:
        t = run.truth
        keep = (t.side != ("far" if cfg.features.side == "near" else "near"))
        t = t.select(keep)
        labels = np.where(t.view_dependent, "view_dependent", "view_independent")
        match = match_to_truth(run.features.xy, t.point, cfg.truth_tolerance, truth_labels=labels,
                               truth_classes=t.label)
        m = match.metrics
        names = np.array([f"{v}:{c}:{k}" for v, c, k in zip(labels, t.label, t.kind)] + ["none"])
        labels_f = names[np.where(match.feature_truth >= 0, match.feature_truth, len(t))]
        run.scored.truth_labels = labels_f
        add(totals.setdefault("all", {}), m)
        for split in ("by_label", "by_class"):
            for key, sub in m.get(split, {}).items():
                add(totals.setdefault(split, {}).setdefault(key, {}), sub)

    def with_ratios(c):
        return {**c, **prf(c["matched"], c["n_features"], c["n_truth"])}

    out = {"tolerance_m": cfg.truth_tolerance,
           **with_ratios(totals.get("all", {"n_features": 0, "n_truth": 0, "matched": 0}))}
    for split in ("by_label", "by_class"):
        out[split] = {k: with_ratios(v) for k, v in sorted(totals.get(split, {}).items())}
    return out


def run_repeatability(config: ExperimentConfig | None = None, scene=None, progress=None,
                      scans=None) -> RepeatabilityResult:
    """Run the experiment; ``progress`` (optional) is called with a step count.

    ``scene`` may be passed already loaded (it must be the one ``config.scene`` names),
    and ``scans`` already simulated by :func:`simulate_scans` with the config's ladar
    and seed (as ``gradedge compare`` does, to give every detector the same scans).
    """
    import time

    import scenes
    import sim

    cfg = config or ExperimentConfig()
    timings = {}
    t0 = time.perf_counter()
    scene = scene if scene is not None else scenes.load(cfg.scene)
    if len(scene.poses) < 2:
        raise ValueError(f"scene {scene.name!r} has {len(scene.poses)} vehicle pose(s); the experiment needs at least 2")
    if scans is None:
        scans = simulate_scans(scene, cfg.ladar_config(), cfg.seed, progress)
    elif len(scans) != len(scene.poses):
        raise ValueError(f"scans: expected one per pose of {scene.name!r} ({len(scene.poses)}), got {len(scans)}")
    timings["simulate_s"] = time.perf_counter() - t0

    runs = []
    timings["detect_s"] = 0.0
    for i, (pose, scan) in enumerate(zip(scene.poses, scans)):
        t0 = time.perf_counter()
        result = ge.detect_scan(scan, detector=cfg.detector.name, **detector_kwargs(cfg.detector, cfg.seed, i))
        timings["detect_s"] += time.perf_counter() - t0
        scored = scan_features(scan, result, cfg.features.side, cfg.features.gaps, scan_id=i)
        runs.append(PoseRun(tuple(pose), scan, result, scored, sim.scan_truth(scan, scene)))

    t0 = time.perf_counter()
    window = score_window([r.scored for r in runs], cfg.radii, [cfg.seed, CHANCE_STREAM], cfg.chance_draws)
    if progress is not None:
        progress(3)
    timings["associate_s"] = time.perf_counter() - t0

    truth = _truth_metrics(runs, cfg)
    assoc = window.associations[cfg.radius]
    # A group is "real" when its centre lies at one of the scene's view-independent
    # discontinuities (wall ends and corners, the enclosure's opening, ...).
    groups = real_groups(assoc.centres, scene.truth.points, np.ones(len(scene.truth.points), bool),
                         cfg.truth_tolerance)
    n_poses = len(scene.poses)
    groups_real = {
        "tolerance_m": cfg.truth_tolerance,
        "all_poses": groups.summary(assoc.sizes == n_poses),
        "at_least_two": groups.summary(assoc.sizes >= 2),
    }
    return RepeatabilityResult(cfg, scene, runs, window, truth, groups_real, timings)
