"""The repeatability experiment in 3-D: a multi-beam ladar, every ring its own stream.

``gradedge repeatability3d [--scene outdoor_3d] [--sensor vlp16] [--detector gradient]``

1. **Scans.**  One sweep of the sensor (:mod:`sim.sensors`, :class:`sim.MultiBeamLadar`)
   from each of the scene's poses; every ring is a :class:`gradedge.Scan`.
2. **Detection.**  Each ring through the detector on its own
   (:class:`gradedge.RingStreams`, fed the sweep column block by column block as a
   sensor delivers it); features are placed as in 2-D
   (:func:`experiments.features.features_from_events`, the occluding side) and become
   3-D points: sample ``i`` of ring ``k`` at ``origin + r_i d_ki``.
3. **Repeatability.**  The features of all rings of a pose form that pose's point set;
   the sets are associated across poses in 3-D (:func:`experiments.association.associate`,
   the same rule with ``d = 3``).  The ``null`` detector's features (each ring's edges
   against open sky) are the free features; the gain is what the detector adds.
   **Chance at equal density per ring**: each draw keeps the free features and replaces
   the own features of every ring of every pose by as many random valid samples *of
   that ring* (not on free samples), so a draw has the detector's features per ring,
   not only per pose; plain chance replaces every feature of each ring by random valid
   samples of that ring.  Counts, gains, ratios and intervals are
   :func:`experiments.scoring.score_metrics`'s, on those draws.
4. **Truth.**  The edges of the meshes (:func:`scene_edges`): creases (adjacent faces
   at more than ``crease_deg``; classed ``vertical`` — building and wall corners and
   ends, ``top`` — roof lines and wall tops, else ``crease``), the feet of the objects
   on the ground (``foot``: an object's bottom outline lifted onto the terrain, a
   concave crease no single mesh has) and, per pose, silhouettes (``silhouette``: an
   edge between a face turned to the sensor and one turned away; the trunks' outlines).
   A ring sees an edge where its cone crosses it (:func:`ring_crossings`: the
   intersections of the ring's elevation cone with each edge segment) and the point is
   in range with a clear line of sight.  Each ring's features are matched one to one
   with that ring's crossings (:func:`experiments.truth.match_to_truth`, 0.3 m):
   precision and recall overall, by object class, by edge kind and by ring.

Truth needs a level sensor (each ring a cone about the vertical); a tilted mount or
a nodding head is refused for it with an error.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import gradedge as ge
from gradedge.experiments.association import DEFAULT_RADII, associate_radii, check_radii, repeat_counts, \
    repeat_counts_batch
from gradedge.experiments.chance import ChanceBaseline, _block_draws, _subsets
from gradedge.experiments.features import features_from_events, free_features
from gradedge.experiments.scoring import WindowScore, score_metrics
from gradedge.experiments.truth import DEFAULT_TOLERANCE, match_to_truth, prf
from gradedge.errors import GradedgeError

__all__ = ["ThreeDConfig", "Edges", "scene_edges", "silhouette_edges", "ring_crossings", "RingFeatures",
           "PoseFeatures", "pose_features", "chance_per_ring", "run_repeatability3d", "ThreeDResult",
           "add_parser", "EDGE_KINDS"]

#: The presets of :data:`sim.sensors.SENSOR_PRESETS` the experiment takes: the level ones
#: (the truth needs every ring to be a cone about the vertical; ``nodding`` is not).
#: Named here so that building the CLI's parser does not import the simulator.
LEVEL_SENSORS = ("vlp16", "hdl32e", "os1_64", "os1_128", "paper", "sick")

#: Kinds of true 3-D edges.
EDGE_KINDS = ("vertical", "top", "crease", "foot", "silhouette")


class ThreeDError(GradedgeError):
    """A 3-D experiment setting that cannot be run; the message names the key."""


@dataclass(frozen=True)
class ThreeDConfig:
    """The 3-D experiment.  Lengths in m, angles in degrees where the name says ``_deg``.

    Attributes
    ----------
    scene : str
        Scene name or file.
    sensor : str
        A preset of :data:`sim.sensors.SENSOR_PRESETS`.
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
        Ray casting backend of :class:`sim.World`.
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
        return {k: v for k, v in d.items() if v is not None}

    def sensor_config(self):
        from gradedge.sim.sensors import sensor_preset

        return sensor_preset(self.sensor, sensor_height=self.sensor_height)

    def detector_kwargs(self, scan: ge.Scan) -> dict:
        kw = {"range_min": scan.range_min, "range_max": scan.range_max}
        if self.gate is not None:
            kw["gate"] = float(self.gate)
        return kw


# --------------------------------------------------------------------------- truth
@dataclass(frozen=True, eq=False)
class Edges:
    """Line segments of true discontinuities.

    ``a``, ``b`` (e, 3) float: ends (m, world); ``object_index`` (e,) int; ``label``
    (e,) str: the object's class; ``kind`` (e,) str, one of :data:`EDGE_KINDS`.
    """

    a: np.ndarray
    b: np.ndarray
    object_index: np.ndarray
    label: np.ndarray
    kind: np.ndarray

    def __len__(self):
        return int(self.a.shape[0])

    @staticmethod
    def concat(parts: list["Edges"]) -> "Edges":
        parts = [p for p in parts if len(p)]
        if not parts:
            return Edges(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, "<U10"),
                         np.zeros(0, "<U10"))
        return Edges(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("a", "b", "object_index", "label",
                                                                                  "kind")))


def _ground_height(scene):
    """A function (x, y) -> ground height (m) from the scene's terrain objects (max over
    them; 0 where there is none), by bilinear interpolation of their height grids."""
    grounds = [o for o in scene.objects if o.kind == "terrain"]

    def height(x, y):
        h = np.zeros_like(np.asarray(x, dtype=np.float64))
        for o in grounds:
            gx, gy, z = o.info["grid_x"], o.info["grid_y"], o.info["heights"]
            ox, oy, yaw = o.pose
            c, s = math.cos(yaw), math.sin(yaw)
            u = c * (x - ox) + s * (y - oy)  # world -> local
            v = -s * (x - ox) + c * (y - oy)
            inside = (u >= gx[0]) & (u <= gx[-1]) & (v >= gy[0]) & (v <= gy[-1])
            i = np.clip(np.searchsorted(gx, u) - 1, 0, len(gx) - 2)
            j = np.clip(np.searchsorted(gy, v) - 1, 0, len(gy) - 2)
            fu = np.clip((u - gx[i]) / (gx[i + 1] - gx[i]), 0, 1)
            fv = np.clip((v - gy[j]) / (gy[j + 1] - gy[j]), 0, 1)
            hz = (z[i, j] * (1 - fu) * (1 - fv) + z[i + 1, j] * fu * (1 - fv) + z[i, j + 1] * (1 - fu) * fv
                  + z[i + 1, j + 1] * fu * fv)
            h = np.where(inside, np.maximum(h, hz), h)
        return h

    return height


def scene_edges(scene, crease_deg: float = 60.0, foot_step: float = 0.5) -> Edges:
    """The view-independent true edges of ``scene``: creases and feet (module docstring).

    Ground objects (kind ``terrain``) have no edges of their own.  Crease edges whose
    two ends lie at or below z = 0.01 m are an object's bottom outline: they become
    ``foot`` edges, cut to at most ``foot_step`` (m) and lifted onto the ground.
    """
    limit = math.radians(crease_deg)
    height = _ground_height(scene)
    parts = []
    for idx, o in enumerate(scene.objects):
        if o.kind == "terrain":
            continue
        m = o.mesh
        ang = m.face_adjacency_angles
        sel = ang > limit
        e = m.face_adjacency_edges[sel]
        V = np.asarray(m.vertices)
        a, b = V[e[:, 0]], V[e[:, 1]]
        bottom = (a[:, 2] <= 0.01) & (b[:, 2] <= 0.01)
        d = b - a
        length = np.linalg.norm(d, axis=1)
        vertical = np.abs(d[:, 2]) >= 0.9 * length
        top = ~vertical & (np.minimum(a[:, 2], b[:, 2]) >= float(V[:, 2].max()) - 0.05)
        kind = np.where(vertical, "vertical", np.where(top, "top", "crease"))
        keep = ~bottom
        parts.append(Edges(a[keep], b[keep], np.full(int(keep.sum()), idx), np.full(int(keep.sum()), o.label),
                           kind[keep].astype("<U10")))
        # feet: the bottom outline, cut and lifted onto the ground
        fa, fb = a[bottom], b[bottom]
        if fa.shape[0]:
            n_cut = np.maximum(1, np.ceil(np.linalg.norm(fb - fa, axis=1) / foot_step)).astype(np.int64)
            rep = np.repeat(np.arange(fa.shape[0]), n_cut)
            k = np.concatenate([np.arange(c) for c in n_cut])
            t0, t1 = (k / n_cut[rep])[:, None], ((k + 1) / n_cut[rep])[:, None]
            p0 = fa[rep] + t0 * (fb[rep] - fa[rep])
            p1 = fa[rep] + t1 * (fb[rep] - fa[rep])
            p0[:, 2] = height(p0[:, 0], p0[:, 1])
            p1[:, 2] = height(p1[:, 0], p1[:, 1])
            parts.append(Edges(p0, p1, np.full(rep.shape[0], idx), np.full(rep.shape[0], o.label),
                               np.full(rep.shape[0], "foot", dtype="<U10")))
    return Edges.concat(parts)


def silhouette_edges(scene, origin, crease_deg: float = 60.0) -> Edges:
    """Edges between a face turned to ``origin`` ((3,) m) and one turned away, that are
    no crease (those are in :func:`scene_edges`) and not at an object's bottom."""
    origin = np.asarray(origin, dtype=np.float64)
    limit = math.radians(crease_deg)
    parts = []
    for idx, o in enumerate(scene.objects):
        if o.kind == "terrain":
            continue
        m = o.mesh
        adj = m.face_adjacency
        N = m.face_normals
        C = m.triangles_center
        facing = np.einsum("ij,ij->i", N, C - origin) < 0.0
        sel = (facing[adj[:, 0]] != facing[adj[:, 1]]) & (m.face_adjacency_angles <= limit)
        e = m.face_adjacency_edges[sel]
        V = np.asarray(m.vertices)
        a, b = V[e[:, 0]], V[e[:, 1]]
        keep = ~((a[:, 2] <= 0.01) & (b[:, 2] <= 0.01))
        n = int(keep.sum())
        parts.append(Edges(a[keep], b[keep], np.full(n, idx), np.full(n, o.label),
                           np.full(n, "silhouette", dtype="<U10")))
    return Edges.concat(parts)


def ring_crossings(edges: Edges, origin, elevations) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each ring's cone crosses the edges.

    Ring ``k`` of a level sensor at ``origin`` ((3,) m) sweeps the cone of points at
    elevation ``elevations[k]`` (rad) seen from there.  On the segment
    ``p(t) = a + t (b - a)``, t in [0, 1], the cone is
    ``(z(t) - z_o)² = tan² e · |p_xy(t) - o_xy|²`` with ``z(t) - z_o`` of the sign of e:
    a quadratic in t, solved per edge and ring.

    Returns
    -------
    points : (c, 3) float
        Crossing points (m).
    edge : (c,) int
        Index of the edge crossed.
    ring : (c,) int
        Ring index.
    """
    o = np.asarray(origin, dtype=np.float64)
    A = edges.a - o
    D = edges.b - edges.a
    pts, eidx, ridx = [], [], []
    Dxy2 = D[:, 0] ** 2 + D[:, 1] ** 2
    AD = A[:, 0] * D[:, 0] + A[:, 1] * D[:, 1]
    Axy2 = A[:, 0] ** 2 + A[:, 1] ** 2
    for k, e in enumerate(elevations):
        T2 = math.tan(e) ** 2
        c2 = D[:, 2] ** 2 - T2 * Dxy2
        c1 = 2.0 * (A[:, 2] * D[:, 2] - T2 * AD)
        c0 = A[:, 2] ** 2 - T2 * Axy2
        with np.errstate(invalid="ignore", divide="ignore"):
            disc = c1 * c1 - 4.0 * c2 * c0
            quad = np.abs(c2) > 1e-12 * (np.abs(c1) + np.abs(c0) + 1e-300)
            sq = np.sqrt(np.maximum(disc, 0.0))
            r1 = np.where(quad, (-c1 - sq) / (2.0 * c2), -c0 / c1)
            r2 = np.where(quad, (-c1 + sq) / (2.0 * c2), np.nan)
            r2 = np.where(r2 == r1, np.nan, r2)  # a double root (the horizontal ring, a tangent) counts once
        ok_disc = ~quad | (disc >= 0.0)
        for r in (r1, r2):
            good = ok_disc & np.isfinite(r) & (r >= 0.0) & (r <= 1.0)
            i = np.flatnonzero(good)
            if i.size == 0:
                continue
            p = edges.a[i] + r[i, None] * D[i]
            dz = p[:, 2] - o[2]
            good2 = (np.sign(dz) == np.sign(e)) | (np.abs(dz) < 1e-9)  # the cone's own nappe
            pts.append(p[good2])
            eidx.append(i[good2])
            ridx.append(np.full(int(good2.sum()), k))
    if not pts:
        return np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(pts), np.concatenate(eidx), np.concatenate(ridx)


def visible_points(world, origin, points, range_min: float, range_max: float, margin: float = 0.05) -> np.ndarray:
    """(c,) bool: ``points`` ((c, 3) m) in range from ``origin`` with nothing in the way
    (a segment to ``margin`` m short of the point meets no surface)."""
    o = np.asarray(origin, dtype=np.float64)
    d = points - o
    dist = np.linalg.norm(d, axis=1)
    ok = (dist >= range_min) & (dist <= range_max) & (dist > 2 * margin)
    out = np.zeros(points.shape[0], bool)
    i = np.flatnonzero(ok)
    if i.size:
        ends = o + d[i] * ((dist[i] - margin) / dist[i])[:, None]
        hits = world.cast_segments(np.broadcast_to(o, (i.size, 3)).copy(), ends)
        out[i] = ~np.isfinite(hits.distance)
    return out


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


def pose_features(sweep, events_per_ring, side: str = "near") -> PoseFeatures:
    """Place each ring's events (``events_per_ring[k]``: a list of :class:`gradedge.Event`
    in stream order) as 3-D points, with the ring's free features and candidates."""
    rings = []
    for k, (scan, events) in enumerate(zip(sweep.rings, events_per_ring)):
        pts3 = sweep.points(k)
        f = features_from_events(scan, _Events(events), side)
        free = free_features(scan, side)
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
    Draws come in blocks, as in :func:`experiments.chance.chance_baseline`: per block,
    pose 0's rings in order, then pose 1's, ..., each ring's ``k`` samples the ``k``
    smallest of its ``m`` uniform keys (``experiments.chance._subsets``), and the block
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
    block = _block_draws(max((c.shape[0] for _, per in plan for c, _ in per), default=1))
    for d0 in range(0, draws, block):
        b = min(block, draws - d0)
        # (b, n, 3): every draw's points, pose by pose, each pose's fixed points then its rings'
        xy = np.concatenate([np.concatenate([np.broadcast_to(fixed, (b,) + fixed.shape)]
                                            + [c[_subsets(rng, b, c.shape[0], k)] for c, k in per], axis=1)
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
        """``metrics.json``: the scoring of :func:`experiments.scoring.score_metrics` (3-D,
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
        rows = self.truth_rows
        out = {"tolerance_m": self.config.tolerance, "crease_deg": self.config.crease_deg}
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
        for r in rows:
            a = by_ring.setdefault(r["ring"], {"n_truth": 0, "n_features": 0, "matched": 0})
            for f in a:
                a[f] += r[f]
        out["by_ring"] = [{"ring": k, "elevation_deg": math.degrees(self.config.sensor_config().elevations[k]),
                           **v, **prf(v["matched"], v["n_features"], v["n_truth"])} for k, v in sorted(by_ring.items())]
        return out


def run_repeatability3d(config: ThreeDConfig | None = None) -> ThreeDResult:
    """Simulate, detect per ring, associate in 3-D, score against chance and the truth."""
    import gradedge.scenes as scenes
    import gradedge.sim as sim

    c = config or ThreeDConfig()
    timings = {}
    t = time.perf_counter()
    scene = scenes.load(c.scene)
    sensor = c.sensor_config()
    if not sensor.level:
        raise ThreeDError(f"sensor {sensor.name!r} is not level (a tilted mount or a nodding head): the 3-D truth "
                          f"needs each ring to be a cone about the vertical")
    if len(scene.poses) < 2:
        raise ThreeDError(f"scene {scene.name!r} has {len(scene.poses)} pose(s); the experiment needs at least 2")
    ladar = sim.MultiBeamLadar(sensor)
    sweeps = []
    with sim.World(scene, backend=c.backend) as world:
        timings["world_s"] = time.perf_counter() - t
        t = time.perf_counter()
        for i, pose in enumerate(scene.poses):
            sweeps.append(ladar.sweep(world, pose, np.random.default_rng([c.seed, i])))
        timings["simulate_s"] = time.perf_counter() - t
        t = time.perf_counter()
        poses = []
        for i, sw in enumerate(sweeps):
            kw = c.detector_kwargs(sw.rings[0])
            if "seed" in _params(c.detector):
                # per pose, as in the 2-D run (RingStreams appends the ring): one seed for
                # every pose would fire the random control at the same samples of each
                kw["seed"] = [c.seed, 2000, i]
            poses.append(pose_features(sw, detect_sweep(sw, c.detector, c.block, **kw)))
        timings["detect_s"] = time.perf_counter() - t
        t = time.perf_counter()
        edges = scene_edges(scene, c.crease_deg)
        truth_rows = []
        for pf, sw in zip(poses, sweeps):
            sil = silhouette_edges(scene, sw.origin, c.crease_deg)
            allowed = Edges.concat([edges, sil])
            pts, eidx, ring = ring_crossings(allowed, sw.origin, sensor.elevations)
            seen = visible_points(world, sw.origin, pts, sensor.range_min, sensor.range_max)
            pts, eidx, ring = pts[seen], eidx[seen], ring[seen]
            for rf in pf.rings:
                sel = ring == rf.ring
                tm = match_to_truth(rf.points, pts[sel], c.tolerance, truth_labels=allowed.kind[eidx[sel]],
                                    truth_classes=allowed.label[eidx[sel]])
                mm = tm.metrics
                truth_rows.append({"ring": rf.ring, "n_features": mm["n_features"], "n_truth": mm["n_truth"],
                                   "matched": mm["matched"], "by_class": _counts(mm.get("by_class", {})),
                                   "by_kind": _counts(mm.get("by_label", {}))})
        timings["truth_s"] = time.perf_counter() - t
    t = time.perf_counter()
    radii = c.radii
    assocs = associate_radii([pf.points for pf in poses], radii)
    null = np.array(repeat_counts([pf.free_points for pf in poses], radii))
    chance = chance_per_ring(poses, radii, np.random.default_rng([c.seed, 0]), c.draws, gain=False)
    chance_gain = chance_per_ring(poses, radii, np.random.default_rng([c.seed, 1]), c.draws, gain=True)
    window = WindowScore(0, tuple(radii), poses, assocs, null, chance, chance_gain, {})
    timings["score_s"] = time.perf_counter() - t
    return ThreeDResult(c, scene, sweeps, poses, window, truth_rows, timings)


def _params(name: str) -> set:
    import inspect

    try:
        return set(inspect.signature(ge.resolve_detector(name).factory).parameters)
    except (TypeError, ValueError):  # a factory without an inspectable signature
        return set()


def _counts(split: dict) -> dict:
    return {k: {f: int(v[f]) for f in ("n_truth", "n_features", "matched")} for k, v in split.items()}


# --------------------------------------------------------------------------- output
def summary(metrics: dict) -> str:
    """The run's table: gain and chance per radius, then truth by class, kind and ring."""
    from gradedge.experiments.scoring import format_ratio

    lines = [f"{metrics['sensor']['name']} ({metrics['sensor']['rings']} rings) on {metrics['config']['scene']}, "
             f"{metrics['n_poses']} poses, detector {metrics['config']['detector']}: "
             f"{np.mean(metrics['features_per_pose']):.0f} features a sweep",
             f"{'radius':>7} | {'all poses: gain':>15} {'chance gain [95 %]':>20} {'ratio':>7} | {'count':>6} "
             f"{'null':>5} | {'>= 2: gain':>10} {'chance':>8}"]
    for row in metrics["by_radius"]:
        lo, hi = row["chance_gain_all_ci95"]
        lines.append(f"{row['radius_m']:>6g}m | {row['gain_all']:>15} {row['chance_gain_all']:>9.2f} "
                     f"[{lo:g}, {hi:g}]{'':>3} {format_ratio(row, 'ratio_gain_all'):>7} | "
                     f"{row['repeated_all']:>6} {row['null_repeated_all']:>5} | {row['gain_at_least_two']:>10} "
                     f"{row['chance_gain_at_least_two']:>8.2f}")
    tr = metrics["truth"]

    def f(v):
        return "n/a" if v is None else f"{v:.2f}"

    lines.append(f"truth (ring crossings of creases, feet and silhouettes, within {tr['tolerance_m']} m): "
                 f"precision {f(tr['precision'])}, recall {f(tr['recall'])} ({tr['matched']} of {tr['n_truth']})")
    for split in ("by_class", "by_kind"):
        lines.append("  " + ", ".join(f"{k} {f(v['precision'])}/{f(v['recall'])} ({v['n_truth']})"
                                      for k, v in tr[split].items()))
    lines.append("  by ring (elevation: precision/recall): " + ", ".join(
        f"{r['elevation_deg']:+.1f}: {f(r['precision'])}/{f(r['recall'])}" for r in tr["by_ring"]))
    return "\n".join(lines)


def save_figure(result: ThreeDResult, path: Path) -> Path:
    """Plan (x-y) and side (x-z) views: pose 0's returns, every pose's features, the
    groups found from all poses at the headline radius, and the true edges."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 9), dpi=100)
    FigureCanvasAgg(fig)
    ax_plan = fig.add_subplot(2, 1, 1)
    ax_side = fig.add_subplot(2, 1, 2)
    sw = result.sweeps[0]
    cloud = np.concatenate([sw.points(k)[s.valid] for k, s in enumerate(sw.rings)])
    edges = scene_edges(result.scene, result.config.crease_deg)
    for ax, (i, j), name in ((ax_plan, (0, 1), "plan (x-y)"), (ax_side, (0, 2), "side (x-z)")):
        ax.scatter(cloud[:, i], cloud[:, j], s=0.2, c="0.75", label="pose 0 returns", rasterized=True)
        segs = np.stack([edges.a[:, [i, j]], edges.b[:, [i, j]]], axis=1)
        ax.add_collection(LineCollection(segs, colors="k", linewidths=0.4, alpha=0.5, label="true edges"))
        for p, pf in enumerate(result.poses):
            pts = pf.points
            ax.scatter(pts[:, i], pts[:, j], s=3, label=f"features, pose {p}")
        assoc = result.window.associations[result.config.radius]
        centres = np.asarray(assoc.centres)[np.asarray(assoc.sizes) == len(result.poses)] \
            if len(assoc.sizes) else np.zeros((0, 3))
        if centres.shape[0]:
            ax.scatter(centres[:, i], centres[:, j], s=60, facecolors="none", edgecolors="r",
                       label=f"found from all poses ({result.config.radius:g} m)")
        for pf in result.poses:
            ax.plot(pf.origin[i], pf.origin[j], "k^", ms=6)
        ax.set_title(f"{result.scene.name}, {result.config.sensor}, {result.config.detector}: {name}")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)" if j == 1 else "z (m)")
        if j == 1:
            ax.set_aspect("equal")
    ax_plan.legend(fontsize=6, loc="upper right", ncol=2, markerscale=3)
    fig.tight_layout()
    fig.savefig(path)
    return path


def write_result(result: ThreeDResult, run_dir: Path, figures: bool = True) -> dict:
    from gradedge.experiments.config import dump_toml
    from gradedge.experiments.results import write_json, write_run_json

    (run_dir / "config.toml").write_text(dump_toml({"repeatability3d": result.config.to_dict()}), encoding="utf-8")
    metrics = result.metrics()
    write_json(run_dir / "metrics.json", metrics)
    t = time.perf_counter()
    if figures:
        save_figure(result, run_dir / "repeatability3d.png")
    result.timings["files_s"] = time.perf_counter() - t
    write_run_json(run_dir, result.timings)
    (run_dir / "summary.txt").write_text(summary(metrics) + "\n", encoding="utf-8")
    return metrics


def add_parser(subparsers):
    """Register ``gradedge repeatability3d``."""
    p = subparsers.add_parser("repeatability3d", help="the repeatability experiment with a multi-beam 3-D ladar")
    # the fields' defaults, without ThreeDConfig()'s check (it imports the simulator)
    d = argparse.Namespace(**{f.name: f.default for f in dataclasses.fields(ThreeDConfig)})
    p.add_argument("--scene", default=d.scene, help=f"scene name or file (default {d.scene})")
    p.add_argument("--sensor", default=d.sensor, help=f"sensor preset, one of {', '.join(LEVEL_SENSORS)} "
                   f"(default {d.sensor})")
    p.add_argument("--sensor-height", type=float, default=d.sensor_height, help="m above z = 0 (default 1.8)")
    p.add_argument("--detector", default=d.detector, help="a name in gradedge list detectors (default gradient)")
    p.add_argument("--gate", type=float, help="the detector's gate (default: its own)")
    p.add_argument("--radius", type=float, default=d.radius, help="headline radius in m (default 1.0)")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--draws", type=int, default=d.draws, help="chance draws (default 200)")
    p.add_argument("--backend", default=d.backend, help="ray casting: pybullet (default) or embree")
    p.add_argument("--out", default="results", help="results folder (default results/)")
    p.add_argument("--no-figures", action="store_true")
    p.set_defaults(func=cmd_repeatability3d)
    return p


def cmd_repeatability3d(args) -> int:
    from gradedge.experiments.results import RunDir

    config = ThreeDConfig(scene=args.scene, sensor=args.sensor, sensor_height=args.sensor_height,
                          detector=args.detector, gate=args.gate, radius=args.radius, seed=args.seed,
                          draws=args.draws, backend=args.backend)
    with RunDir(args.out, f"{Path(config.scene).stem}_{config.sensor}_{config.detector}_3d") as run:
        result = run_repeatability3d(config)
        metrics = write_result(result, run.path, figures=not args.no_figures)
    print(summary(metrics))
    print(f"\nresults: {run.final}")
    return 0
