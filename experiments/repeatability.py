"""The multi-position repeatability experiment of Section 5 (Figs. 11–12), simulated.

For each vehicle pose of a scene: one full sweep, the detector run on-line over it,
each break placed in the world.  Features of the poses are then associated within a
radius (footnote 5: 1 m; :func:`experiments.association.associate` fixes the rule),
the counts are compared with a chance baseline of the same density
(:func:`experiments.chance.chance_baseline`), and the features are scored against the
simulator's true discontinuities (:func:`experiments.truth.match_to_truth`).

Where a feature lies
--------------------
A ``gradient`` event is a break between the last sample of the ended track and the
first of the next.  ``side = "near"`` (default) places it on the nearer of the two —
the occluding edge, which stays put when the sensor moves; ``"far"`` on the first
sample of the new track, where the gate broke (the start of a shadow, which moves).
With ``gaps = true`` a track ended by no return (+inf, REP 117) is a feature at its
last valid sample, and a track started after no return one at its first: edges
against open sky.  Gaps made of other invalid values (NaN, −inf) are not features.

Three variants are always scored: the configured one, the other side, and gradient
events only.  The experiment is deterministic: the scan of pose ``i`` draws from
``default_rng([seed, i])`` and the chance baseline from ``default_rng([seed, 1000])``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import gradedge as ge
from experiments.association import Association, associate
from experiments.chance import ChanceBaseline, chance_baseline, ratio_to_chance
from experiments.config import ExperimentConfig
from experiments.truth import match_to_truth, prf, real_groups

__all__ = ["Features", "PoseRun", "RepeatabilityResult", "features_from_events", "run_repeatability",
           "simulate_scans"]

CHANCE_STREAM = 1000

#: The headline counts of a run, in the order metrics.json lists them (also the
#: per-window quantities whose spread a real-log run reports).
COUNT_KEYS = ("repeated_all", "repeated_at_least_two", "chance_repeated_all", "chance_repeated_at_least_two",
              "ratio_all", "ratio_at_least_two")


@dataclass(frozen=True, eq=False)
class Features:
    """The features of one scan, one row each.

    Attributes (m rows): ``index`` (sample the feature is placed at), ``event_index``
    (sample where the event was noted), ``kind`` ("gradient" | "gap" | "resume"),
    ``bearing`` (rad, vehicle frame), ``range`` (m), ``xy`` (m, 2) world,
    ``D`` (Eq. 11, NaN for gaps).
    """

    index: np.ndarray
    event_index: np.ndarray
    kind: np.ndarray
    bearing: np.ndarray
    range: np.ndarray
    xy: np.ndarray
    D: np.ndarray

    def __len__(self):
        return int(self.index.size)

    def select(self, mask) -> "Features":
        return Features(**{k: getattr(self, k)[mask] for k in self.__dataclass_fields__})


def features_from_events(scan: ge.Scan, result: ge.DetectionResult, side: str = "near",
                         gaps: bool = True) -> Features:
    """Place the events of a detector run in the world (see the module docstring)."""
    if side not in ("near", "far"):
        raise ValueError(f"side must be 'near' or 'far', got {side!r}")
    rows = []
    ranges = scan.ranges
    for e in result.events:
        if e.kind == "gradient":
            i = e.near_index() if side == "near" else e.next_index
            rows.append((i, e.index, e.kind, e.D))
        elif gaps and e.kind == "gap" and e.last_index is not None and e.range == math.inf:
            rows.append((e.last_index, e.index, e.kind, math.nan))
        elif gaps and e.kind == "resume" and ranges[e.index - 1] == math.inf:
            rows.append((e.index, e.index, e.kind, math.nan))
    index = np.array([r[0] for r in rows], dtype=np.int64)
    xy = scan.points()[index] if rows else np.zeros((0, 2))
    return Features(
        index=index,
        event_index=np.array([r[1] for r in rows], dtype=np.int64),
        kind=np.array([r[2] for r in rows], dtype="<U8"),
        bearing=scan.bearings[index],
        range=ranges[index],
        xy=xy,
        D=np.array([r[3] for r in rows], dtype=np.float64),
    )


@dataclass(eq=False)
class PoseRun:
    """One pose: its scan, the detector's result, the features and the scan's truth."""

    pose: tuple
    scan: ge.Scan
    detection: ge.DetectionResult
    features: Features
    truth: object  # sim.ScanTruth
    #: (m,) str per feature: "<view>:<class>:<kind>" of the true discontinuity it
    #: matched within the tolerance, or "none"
    truth_labels: np.ndarray | None = None


@dataclass(eq=False)
class Variant:
    """Association and chance baseline of one way of placing features."""

    name: str
    points: list
    associations: dict  # radius -> Association
    chance: ChanceBaseline

    def counts(self, radius) -> dict:
        a = self.associations[radius]
        j = list(self.chance.radii).index(radius)
        out = {"repeated_all": a.repeated_all, "repeated_at_least_two": a.repeated_at_least_two,
               "chance_repeated_all": float(self.chance.all_mean[j]),
               "chance_repeated_at_least_two": float(self.chance.two_mean[j]),
               "chance_repeated_all_std": float(self.chance.all_std[j]),
               "chance_repeated_at_least_two_std": float(self.chance.two_std[j])}
        out["ratio_all"] = ratio_to_chance(out["repeated_all"], out["chance_repeated_all"])
        out["ratio_at_least_two"] = ratio_to_chance(out["repeated_at_least_two"], out["chance_repeated_at_least_two"])
        return out


@dataclass(eq=False)
class RepeatabilityResult:
    """Everything a repeatability run produced; :meth:`metrics` is what gets saved."""

    config: ExperimentConfig
    scene: object  # scenes.Scene
    runs: list
    variants: dict  # name -> Variant
    truth: dict
    groups_real: dict
    timings: dict = field(default_factory=dict)

    @property
    def default(self) -> Variant:
        return self.variants["default"]

    def association(self, radius=None) -> Association:
        return self.default.associations[self.config.radius if radius is None else radius]

    def metrics(self) -> dict:
        """The JSON-ready summary (no timings: the same config gives the same bytes)."""
        cfg = self.config
        top = self.default.counts(cfg.radius)

        def by_radius(variant):
            return [{"radius_m": r, **variant.counts(r)} for r in cfg.radii]

        return {
            "scene": self.scene.name,
            "detector": cfg.detector.name,
            "detector_config": cfg.detector.kwargs(),
            "features_config": {"side": cfg.features.side, "gaps": cfg.features.gaps},
            "seed": cfg.seed,
            "poses": [list(map(float, p)) for p in self.scene.poses],
            "radius_m": cfg.radius,
            "features_per_pose": [len(r.features) for r in self.runs],
            "gradient_features_per_pose": [int((r.features.kind == "gradient").sum()) for r in self.runs],
            **{k: top[k] for k in COUNT_KEYS},
            "chance_draws": cfg.chance_draws,
            "by_radius": by_radius(self.default),
            "variants": {name: {"features_per_pose": [len(p) for p in v.points], "by_radius": by_radius(v)}
                         for name, v in self.variants.items() if name != "default"},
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
        run.truth_labels = names[np.where(match.feature_truth >= 0, match.feature_truth, len(t))]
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
    det_kwargs = cfg.detector.kwargs()
    timings["detect_s"] = 0.0
    for pose, scan in zip(scene.poses, scans):
        t0 = time.perf_counter()
        result = ge.detect_scan(scan, detector=cfg.detector.name, **det_kwargs)
        timings["detect_s"] += time.perf_counter() - t0
        feats = features_from_events(scan, result, cfg.features.side, cfg.features.gaps)
        runs.append(PoseRun(tuple(pose), scan, result, feats, sim.scan_truth(scan, scene)))

    t0 = time.perf_counter()
    other_side = "far" if cfg.features.side == "near" else "near"
    placements = {
        "default": [r.features.xy for r in runs],
        f"{other_side}_side": [features_from_events(r.scan, r.detection, other_side, cfg.features.gaps).xy
                               for r in runs],
        "gradient_only": [r.features.select(r.features.kind == "gradient").xy for r in runs],
    }
    candidates = [r.scan.points()[r.scan.valid] for r in runs]
    variants = {}
    for k, (name, points) in enumerate(placements.items()):
        assocs = {r: associate(points, r) for r in cfg.radii}
        chance = chance_baseline(candidates, [len(p) for p in points], cfg.radii,
                                 rng=np.random.default_rng([cfg.seed, CHANCE_STREAM + k]), draws=cfg.chance_draws)
        variants[name] = Variant(name, points, assocs, chance)
        if progress is not None:
            progress(1)
    timings["associate_s"] = time.perf_counter() - t0

    truth = _truth_metrics(runs, cfg)
    assoc = variants["default"].associations[cfg.radius]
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
    return RepeatabilityResult(cfg, scene, runs, variants, truth, groups_real, timings)
