"""The repeatability experiment in 3-D: a multi-beam ladar, every ring its own stream.

``gradedge repeatability3d [--scene outdoor_3d] [--sensor vlp16] [--detector gradient]``
(:mod:`gradedge.experiments.cli.cmd_repeatability3d`).

1. **Scans.**  One sweep of the sensor (:mod:`gradedge.sim.sensors`, :class:`gradedge.sim.MultiBeamLadar`)
   from each of the scene's poses; every ring is a :class:`gradedge.Scan`.
2. **Detection.**  Each ring through the detector on its own
   (:class:`gradedge.RingStreams`, fed the sweep column block by column block as a
   sensor delivers it); features are placed as in 2-D
   (:func:`gradedge.experiments.scoring.features.features_from_events`, the occluding side) and become
   3-D points: sample ``i`` of ring ``k`` at ``origin + r_i d_ki``.
3. **Repeatability.**  The features of all rings of a pose form that pose's point set;
   the sets are associated across poses in 3-D (:func:`gradedge.experiments.scoring.association.associate`,
   the same rule with ``d = 3``).  The ``null`` detector's features (each ring's edges
   against open sky) are the free features; the gain is what the detector adds.
   **Chance at equal density per ring**: each draw keeps the free features and replaces
   the own features of every ring of every pose by as many random valid samples *of
   that ring* (not on free samples), so a draw has the detector's features per ring,
   not only per pose; plain chance replaces every feature of each ring by random valid
   samples of that ring.  Counts, gains, ratios and intervals are
   :func:`gradedge.experiments.scoring.metrics.score_metrics`'s, on those draws.
4. **Truth.**  The edges of the meshes (:func:`scene_edges`): creases (adjacent faces
   at more than ``crease_deg``; classed ``vertical`` — building and wall corners and
   ends, ``top`` — roof lines and wall tops, else ``crease``), the feet of the objects
   on the ground (``foot``: an object's bottom outline lifted onto the terrain, a
   concave crease no single mesh has) and, per pose, silhouettes (``silhouette``: an
   edge between a face turned to the sensor and one turned away; the trunks' outlines).
   A ring sees an edge where its cone crosses it (:func:`ring_crossings`: the
   intersections of the ring's elevation cone with each edge segment) and the point is
   in range with a clear line of sight.  Each ring's features are matched one to one
   with that ring's crossings (:func:`gradedge.experiments.scoring.truth_match.match_to_truth`, 0.3 m):
   precision and recall overall, by object class, by edge kind and by ring.

Truth needs a level sensor (each ring a cone about the vertical); a tilted mount or
a nodding head is refused for it with an error.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

import gradedge as ge
from gradedge.errors import GradedgeError
from gradedge.experiments.run_config import LEVEL_SENSORS
from gradedge.experiments.scoring.association import (DEFAULT_RADII, associate_radii, check_radii, repeat_counts,
                                                       repeat_counts_batch)
from gradedge.experiments.scoring.chance import ChanceBaseline, block_draws, random_subsets
from gradedge.experiments.scoring.features import features_from_events, free_features
from gradedge.experiments.scoring.metrics import score_metrics
from gradedge.experiments.scoring.truth_match import DEFAULT_TOLERANCE, match_to_truth, prf
from gradedge.experiments.scoring.window import WindowScore

__all__ = ["ThreeDConfig", "ThreeDError", "RingFeatures", "PoseFeatures", "pose_features", "chance_per_ring",
           "run_repeatability3d", "run_config", "three_d_config", "ThreeDScorer", "ThreeDResult", "LEVEL_SENSORS"]


class ThreeDError(GradedgeError):
    """A 3-D experiment setting that cannot be run; the message names the key."""


#: Past this many poses in one window, a failed search for the paper's groups says how to
#: cut the poses into windows of nearby ones (``[protocol] poses_per_window``).
LONG_WINDOW_POSES = 8


@dataclass(frozen=True)
class ThreeDConfig:
    """The 3-D experiment.  Lengths in m, angles in degrees where the name says ``_deg``.

    Attributes
    ----------
    scene : str
        Scene name or file.
    sensor : str
        A preset of :data:`gradedge.sim.sensors.SENSOR_PRESETS`.
    sensor_height : float
        Height of the sensor above z = 0 (m), > 0.
    detector : str
        A name in :data:`gradedge.DETECTORS`; ``gate`` None: its default.
    seed : int
        Seeds the noise of every sweep and the chance draws.
    radius : float
        The headline association radius (m), one of ``radii``.
    draws : int
        Chance draws (>= 2).
    crease_deg : float
        Dihedral angle beyond which a mesh edge is a crease, in (0, 180).
    tolerance : float
        Feature-truth matching distance (m).
    backend : str
        Ray casting backend of :class:`gradedge.sim.World`.
    block : int
        Columns a ring stream is fed at a time (the on-line delivery).
    """

    scene: str = "outdoor_3d"
    sensor: str = "vlp16"
    sensor_height: float = 1.8
    detector: str = "gradient"
    gate: float | None = None
    seed: int = 0
    radius: float = 1.0
    radii: tuple = DEFAULT_RADII
    draws: int = 200
    crease_deg: float = 60.0
    tolerance: float = DEFAULT_TOLERANCE
    backend: str = "pybullet"
    block: int = 64
    #: The detector's other keywords (``update``, its own parameters); None: none.
    params: dict | None = None

    def __post_init__(self):
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731
        if not isinstance(self.detector, str):
            raise ThreeDError(f"detector must be a detector name, got {self.detector!r}")
        try:
            ge.resolve_detector(self.detector)  # built-in, module:Class or an entry point
        except ge.GradedgeError as exc:
            raise ThreeDError(f"detector: {exc}") from None
        from gradedge.sim.sensors import SENSOR_PRESETS

        if self.sensor not in SENSOR_PRESETS:
            raise ThreeDError(f"sensor: unknown sensor preset {self.sensor!r}; known presets: "
                              f"{', '.join(sorted(SENSOR_PRESETS))}")
        for k, lo in (("sensor_height", 0.0), ("tolerance", 0.0)):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= lo:
                raise ThreeDError(f"{k} must be a finite number > {lo:g} (m), got {v!r}")
            s(k, float(v))
        if isinstance(self.crease_deg, bool) or not isinstance(self.crease_deg, (int, float)) \
                or not 0.0 < self.crease_deg < 180.0:
            raise ThreeDError(f"crease_deg must be in (0, 180) degrees, got {self.crease_deg!r}")
        try:
            s("radii", check_radii(self.radii))
        except ValueError as exc:
            raise ThreeDError(f"radii: {exc}") from None
        if self.radius not in self.radii:
            raise ThreeDError(f"radius {self.radius!r} must be one of radii {list(self.radii)}")
        for k, lo in (("draws", 2), ("block", 1), ("seed", 0)):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise ThreeDError(f"{k} must be an integer >= {lo}, got {v!r}")
        if self.draws > 100_000:
            raise ThreeDError(f"draws must be at most 100000, got {self.draws!r}")
        if self.gate is not None and (isinstance(self.gate, bool) or not isinstance(self.gate, (int, float))
                                      or not math.isfinite(self.gate) or self.gate <= 0):
            raise ThreeDError(f"gate must be a finite number > 0 or unset, got {self.gate!r}")
        from gradedge.sim.world import BACKENDS

        if self.backend not in BACKENDS:
            raise ThreeDError(f"backend must be one of {', '.join(BACKENDS)}, got {self.backend!r}")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["radii"] = list(self.radii)
        return {k: v for k, v in d.items() if v is not None and v != {}}

    def sensor_config(self):
        from gradedge.sim.sensors import sensor_preset

        return sensor_preset(self.sensor, sensor_height=self.sensor_height)

    def detector_kwargs(self, scan: ge.Scan) -> dict:
        kw = {"range_min": scan.range_min, "range_max": scan.range_max, **(self.params or {})}
        if self.gate is not None:
            kw["gate"] = float(self.gate)
        return kw


# --------------------------------------------------------------------------- features
@dataclass(frozen=True, eq=False)
class RingFeatures:
    """One ring of one pose: its features as 3-D points and where chance may draw.

    ``points`` (m, 3): features; ``index`` (m,): their samples; ``kind`` (m,) str;
    ``free`` (m,) bool: on a sample the null detector marks; ``free_points`` (f, 3);
    ``candidates`` (v, 3): valid samples; ``own_candidates`` (v', 3): those not free.
    """

    ring: int
    points: np.ndarray
    index: np.ndarray
    kind: np.ndarray
    free: np.ndarray
    free_points: np.ndarray
    candidates: np.ndarray
    own_candidates: np.ndarray


@dataclass(frozen=True, eq=False)
class PoseFeatures:
    """All rings of one pose."""

    pose: tuple
    origin: np.ndarray
    rings: list

    @property
    def points(self) -> np.ndarray:
        return np.concatenate([r.points for r in self.rings])

    @property
    def free_points(self) -> np.ndarray:
        return np.concatenate([r.free_points for r in self.rings])


class _Events:  # what features_from_events reads of a DetectionResult
    def __init__(self, events):
        self.events = events


def pose_features(sweep, events_per_ring, side: str = "near", gaps: bool = True) -> PoseFeatures:
    """Place each ring's events (``events_per_ring[k]``: a list of :class:`gradedge.Event`
    in stream order) as 3-D points, with the ring's free features and candidates."""
    rings = []
    for k, (scan, events) in enumerate(zip(sweep.rings, events_per_ring)):
        pts3 = sweep.points(k)
        f = features_from_events(scan, _Events(events), side, gaps)
        free = free_features(scan, side, gaps)
        valid = np.flatnonzero(scan.valid)
        own = valid[~np.isin(valid, free.index)]
        rings.append(RingFeatures(k, pts3[f.index], f.index, f.kind, np.isin(f.index, free.index),
                                  pts3[free.index], pts3[valid], pts3[own]))
    return PoseFeatures(sweep.rings[0].pose, np.asarray(sweep.origin), rings)


def detect_sweep(sweep, detector: str, block: int, **config) -> list[list]:
    """Every ring of ``sweep`` through its own stream of ``detector``, ``block`` columns
    at a time (rings of different lengths are fed ring by ring); events per ring, in
    stream order, the sweep's end closing each ring's scan."""
    streams = ge.RingStreams(detector, [s.angle_increment for s in sweep.rings], **config)
    lengths = {len(s) for s in sweep.rings}
    events = [[] for _ in sweep.rings]
    if len(lengths) == 1:
        r = np.array([s.ranges for s in sweep.rings])
        v = np.array([s.variances for s in sweep.rings])
        for a in range(0, r.shape[1], block):
            for k, ev in enumerate(streams.feed(r[:, a:a + block], v[:, a:a + block])):
                events[k].extend(ev)
    else:
        for k, s in enumerate(sweep.rings):
            for a in range(0, len(s), block):
                events[k].extend(streams.feed_ring(k, s.ranges[a:a + block], s.variances[a:a + block]))
    for k, ev in enumerate(streams.end_sweep()):
        events[k].extend(ev)
    if not streams.detectors[0].whole_scan:
        return events  # on-line: already in stream order
    # whole-scan detectors add their features at the end: back into stream order
    return [sorted(ev, key=lambda e: (e.index, e.kind not in ge.STREAM_KINDS)) for ev in events]


# --------------------------------------------------------------------------- chance
def chance_per_ring(poses: list[PoseFeatures], radii, rng: np.random.Generator, draws: int,
                    gain: bool) -> ChanceBaseline:
    """Chance at equal density per ring (module docstring).

    ``gain`` True: each draw keeps every pose's free features and adds, per ring, as
    many random own candidates of that ring as the ring has own features; False:
    every feature of each ring is replaced by as many random valid samples of it.
    Draws come in blocks, as in :func:`gradedge.experiments.scoring.chance.chance_baseline`: per block,
    pose 0's rings in order, then pose 1's, ..., each ring's ``k`` samples the ``k``
    smallest of its ``m`` uniform keys (``gradedge.experiments.scoring.chance.random_subsets``), and the block
    associated in one call (``repeat_counts_batch``); a seed fixes every draw.
    """
    radii_t = tuple(radii)
    plan = []
    for pf in poses:
        per = []
        for rf in pf.rings:
            cand = rf.own_candidates if gain else rf.candidates
            k = int(np.count_nonzero(~rf.free)) if gain else int(rf.points.shape[0])
            if k > cand.shape[0]:
                raise GradedgeError(f"ring {rf.ring} has {k} features but {cand.shape[0]} samples to draw from")
            per.append((cand, k))
        plan.append((pf.free_points if gain else np.zeros((0, 3)), per))
    all_c = np.zeros((draws, len(radii_t)), np.int64)
    two_c = np.zeros((draws, len(radii_t)), np.int64)
    sizes = [len(fixed) + sum(k for _, k in per) for fixed, per in plan]
    block = block_draws(max((c.shape[0] for _, per in plan for c, _ in per), default=1))
    for d0 in range(0, draws, block):
        b = min(block, draws - d0)
        # (b, n, 3): every draw's points, pose by pose, each pose's fixed points then its rings'
        xy = np.concatenate([np.concatenate([np.broadcast_to(fixed, (b,) + fixed.shape)]
                                            + [c[random_subsets(rng, b, c.shape[0], k)] for c, k in per], axis=1)
                             for fixed, per in plan], axis=1)
        all_c[d0:d0 + b], two_c[d0:d0 + b] = repeat_counts_batch(xy, sizes, radii_t)
    per_pose = [sum(k for _, k in per) for _, per in plan]
    return ChanceBaseline(radii=np.array(radii_t), draws=draws, features_per_pose=tuple(per_pose),
                          all_counts=all_c, two_counts=two_c)


# --------------------------------------------------------------------------- the run
@dataclass(eq=False)
class ThreeDResult:
    config: ThreeDConfig
    scene: object
    sweeps: list
    poses: list
    window: WindowScore
    truth_rows: list
    timings: dict

    def metrics(self) -> dict:
        """``metrics.json``: the scoring of :func:`gradedge.experiments.scoring.metrics.score_metrics` (3-D,
        chance per ring), the sensor, features per ring and the truth."""
        c = self.config
        m = score_metrics([self.window], c.radius)
        sensor = c.sensor_config()
        n_feat = np.array([[r.points.shape[0] for r in pf.rings] for pf in self.poses])
        m.update({
            "dimension": 3,
            "config": c.to_dict(),
            "sensor": {"name": sensor.name, "rings": sensor.n_rings,
                       "elevations_deg": [math.degrees(e) for e in sensor.elevations],
                       "samples_per_sweep": int(sum(sensor.ring_samples)), "sensor_height_m": c.sensor_height},
            "n_poses": len(self.poses),
            "features_per_pose": [int(v) for v in n_feat.sum(axis=1)],
            "features_per_ring": [float(v) for v in n_feat.mean(axis=0)],
            "truth": self.truth_metrics(),
        })
        return m

    def truth_metrics(self) -> dict:
        """Precision and recall of every feature against the rings' crossings of the true
        edges, overall, by object class, by edge kind and by ring.  A ring that crosses no
        true edge from any pose (the downward rings over the faceted terrain, whose facet
        creases are below the crease angle) has nothing its features could match: its
        features are reported apart (``rings_without_truth``), not counted as false."""
        with_truth = {r["ring"] for r in self.truth_rows if r["n_truth"] > 0}
        rows = [r for r in self.truth_rows if r["ring"] in with_truth]
        apart = sorted({r["ring"] for r in self.truth_rows} - with_truth)
        elev = self.config.sensor_config().elevations
        out = {"tolerance_m": self.config.tolerance, "crease_deg": self.config.crease_deg,
               "rings_without_truth": {"rings": apart, "elevations_deg": [math.degrees(elev[k]) for k in apart],
                                       "n_features": sum(r["n_features"] for r in self.truth_rows
                                                         if r["ring"] not in with_truth)}}
        n_f = sum(r["n_features"] for r in rows)
        n_t = sum(r["n_truth"] for r in rows)
        matched = sum(r["matched"] for r in rows)
        out.update({"n_features": n_f, "n_truth": n_t, "matched": matched, **prf(matched, n_f, n_t)})
        for split in ("by_class", "by_kind"):
            agg: dict = {}
            for r in rows:
                for key, v in r[split].items():
                    a = agg.setdefault(key, {"n_truth": 0, "n_features": 0, "matched": 0})
                    for f in a:
                        a[f] += v[f]
            out[split] = {k: {**v, **prf(v["matched"], v["n_features"], v["n_truth"])} for k, v in sorted(agg.items())}
        by_ring: dict = {}
        for r in self.truth_rows:
            a = by_ring.setdefault(r["ring"], {"n_truth": 0, "n_features": 0, "matched": 0})
            for f in a:
                a[f] += r[f]
        out["by_ring"] = [{"ring": k, "elevation_deg": math.degrees(self.config.sensor_config().elevations[k]),
                           **v, **prf(v["matched"], v["n_features"], v["n_truth"])} for k, v in sorted(by_ring.items())]
        return out


def run_repeatability3d(config: ThreeDConfig | None = None):
    """Simulate, detect per ring, associate in 3-D, score against chance and the truth:
    the 3-D kind of :func:`gradedge.experiments.pipeline.experiment.run_experiment`, whose
    :class:`~gradedge.experiments.pipeline.experiment.ExperimentResult` it returns (a
    :class:`ThreeDResult`'s attributes, and the protocol's metrics)."""
    from gradedge.experiments.pipeline.experiment import run_experiment

    return run_experiment(run_config(config or ThreeDConfig()))


def run_config(c: ThreeDConfig):
    """The :class:`~gradedge.experiments.run_config.RunConfig` of a 3-D config."""
    from gradedge.experiments.config import DetectorConfig, ExperimentConfig
    from gradedge.experiments.run_config import RunConfig, SensorTable

    params = dict(c.params or {})
    update = params.pop("update", None)
    detector = DetectorConfig(c.detector, gate=c.gate, params=params, **({"update": update} if update else {}))
    return RunConfig(ExperimentConfig(scene=c.scene, seed=c.seed, radius=c.radius, radii=c.radii,
                                      chance_draws=c.draws, truth_tolerance=c.tolerance, detector=detector),
                     sensor=SensorTable(c.sensor, c.sensor_height, c.crease_deg, c.backend, c.block))


def three_d_config(run) -> ThreeDConfig:
    """The :class:`ThreeDConfig` of a 3-D :class:`~gradedge.experiments.run_config.RunConfig`: its
    detector's gate only when not the detector's default, its other keywords (``update``
    only when not ``both``) as ``params``."""
    import inspect

    e, s = run.experiment, run.sensor
    d = e.detector
    default = inspect.signature(ge.resolve_detector(d.name).factory).parameters.get("gate")
    gate = None if default is not None and d.gate == default.default else d.gate
    params = {k: v for k, v in d.kwargs().items() if k != "gate" and not (k == "update" and v == "both")}
    try:
        return ThreeDConfig(scene=e.scene, sensor=s.preset, sensor_height=s.height, detector=d.name, gate=gate,
                            params=params or None, seed=e.seed, radius=e.radius, radii=e.radii, draws=e.chance_draws,
                            crease_deg=s.crease_deg, tolerance=e.truth_tolerance, backend=s.backend, block=s.block)
    except ThreeDError as exc:
        from gradedge.experiments.config import ConfigError

        raise ConfigError(str(exc), table="sensor") from None


class ThreeDScorer:
    """Scores a multi-beam :class:`~gradedge.experiments.sources.frames.SceneSource`'s
    window (:meth:`add`, one: realisation 0), then the run (:meth:`finish`)."""

    def __init__(self, config: ThreeDConfig, scene, side: str = "near", gaps: bool = True):
        self.c, self.scene, self.side, self.gaps = config, scene, side, gaps
        self.sweeps, self.poses, self.truth_rows = [], [], []
        self.timings = {"detect_s": 0.0, "truth_s": 0.0}

    def add(self, window) -> None:
        c = self.c
        if self.poses:
            raise ValueError("a 3-D run scores one window (the scene's poses)")
        for i, frame in enumerate(window.frames):
            t = time.perf_counter()
            sw = frame.sweep
            kw = c.detector_kwargs(sw.rings[0])
            if "seed" in _params(c.detector) and "seed" not in (c.params or {}):
                # per pose, as in the 2-D run (RingStreams appends the ring): one seed for
                # every pose would fire the random control at the same samples of each; a
                # seed the config gives is the detector's, as in the 2-D run
                kw["seed"] = [c.seed, 2000, i]
            pf = pose_features(sw, detect_sweep(sw, c.detector, c.block, **kw), self.side, self.gaps)
            t1 = time.perf_counter()
            self.timings["detect_s"] += t1 - t
            self.sweeps.append(sw)
            self.poses.append(pf)
            truth = frame.truth[0]
            for rf in pf.rings:
                sel = truth.ring == rf.ring
                mm = match_to_truth(rf.points, truth.points[sel], c.tolerance, truth_labels=truth.kind[sel],
                                    truth_classes=truth.label[sel]).metrics
                self.truth_rows.append({"ring": rf.ring, "n_features": mm["n_features"], "n_truth": mm["n_truth"],
                                        "matched": mm["matched"], "by_class": _counts(mm.get("by_class", {})),
                                        "by_kind": _counts(mm.get("by_label", {}))})
            self.timings["truth_s"] += time.perf_counter() - t1

    def finish(self) -> ThreeDResult:
        c, poses = self.c, self.poses
        t = time.perf_counter()
        radii = c.radii
        try:
            assocs = associate_radii([pf.points for pf in poses], radii)
        except ValueError as exc:
            if "search nodes" not in str(exc) or len(poses) <= LONG_WINDOW_POSES:
                raise
            # every pose of a long sequence associated with every other: the groups' search
            # grows with the poses, which a window of nearby poses bounds
            raise ThreeDError(f"{exc} (a window of {len(poses)} poses, each associated with every other: for a "
                              f"sequence of poses, windows of nearby ones: --set protocol.poses_per_window=6)") \
                from None
        null = np.array(repeat_counts([pf.free_points for pf in poses], radii))
        chance = chance_per_ring(poses, radii, np.random.default_rng([c.seed, 0]), c.draws, gain=False)
        chance_gain = chance_per_ring(poses, radii, np.random.default_rng([c.seed, 1]), c.draws, gain=True)
        window = WindowScore(0, tuple(radii), poses, assocs, null, chance, chance_gain, {})
        self.timings["score_s"] = time.perf_counter() - t
        return ThreeDResult(c, self.scene, self.sweeps, poses, window, self.truth_rows, self.timings)


def _params(name: str) -> set:
    import inspect

    try:
        return set(inspect.signature(ge.resolve_detector(name).factory).parameters)
    except (TypeError, ValueError):  # a factory without an inspectable signature
        return set()


def _counts(split: dict) -> dict:
    return {k: {f: int(v[f]) for f in ("n_truth", "n_features", "matched")} for k, v in split.items()}
