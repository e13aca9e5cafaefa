"""A multi-beam (or nodding) ladar: one sweep is a set of ring scans, each a :class:`gradedge.Scan`.

>>> import numpy as np, scenes, sim
>>> from gradedge.sim.multibeam import MultiBeamLadar
>>> ladar = MultiBeamLadar("vlp16")                 # or a sim.sensors.SensorConfig
>>> with sim.World(scenes.load("outdoor_3d")) as world:        # doctest: +SKIP
...     sweep = ladar.sweep(world, (20.0, 15.0, 0.0), np.random.default_rng(0))
...     cloud = sweep.point_cloud()                 # sensor_msgs/PointCloud2-shaped
...     write_pointcloud_bag("run.bag", [sweep])

Each ring is simulated exactly as :class:`gradedge.sim.Ladar` simulates its one scan plane
(:mod:`gradedge.sim.ladar`: sub-rays across the footprint in the ring's azimuth, phasor sum,
the noise model), so a level ring is byte for byte the scan a :class:`gradedge.sim.Ladar`
of the same elevation and step gives from the same pose and generator state
(``tests/unit/sim/test_multibeam.py``).  All rings are cast in one batch; the noise is drawn
ring by ring, ring 0 first, one standard normal per sample.

The ring scans carry their elevation (``Scan.elevation``) and bearings relative to
the vehicle's heading (the mounting yaw added to ``angle_min``), so ``Scan.points()``
is the horizontal projection of the 3-D points for a level sensor; for a pitched or
rolled mount and a nodding head it is not, and :meth:`Sweep.points` gives the 3-D
points in every case.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gradedge import Scan
from gradedge.errors import GradedgeError
from gradedge.sim.ladar import Ladar, PoseError, ScanGeometry, combine_returns, measure_returns
from gradedge.sim.sensors import SensorConfig, SensorError, rot_y, rot_z, sensor_preset

__all__ = ["MultiBeamLadar", "Sweep", "SweepGeometry", "POINT_FIELDS", "write_pointcloud_bag", "read_pointcloud_bag",
           "POINTCLOUD2"]

#: The point layout of :meth:`Sweep.point_cloud`: the fields of a Velodyne/Ouster
#: ROS driver's ``sensor_msgs/PointCloud2`` (x, y, z in m, intensity, ring, time in s
#: from the sweep's first sample), little-endian, 22 bytes a point.
POINT_FIELDS = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("ring", "<u2"),
                         ("time", "<f4")])
#: PointField datatype codes of sensor_msgs/PointField.
_DATATYPE = {np.dtype("<f4"): 7, np.dtype("<u2"): 4}
POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"


@dataclass(frozen=True, eq=False)
class Sweep:
    """One turn of a multi-ring ladar.

    Attributes
    ----------
    sensor : SensorConfig
    rings : tuple of Scan
        Ring ``k``'s scan: ranges (m, REP 117), variances (m²), its elevation (rad)
        and azimuth step; ``meta["ring"] = k``.
    directions : tuple of (n_k, 3) float
        World-frame unit direction of each sample's beam axis, per ring.
    origin : (3,) float
        Sensor position in the world (m).
    rotation : (3, 3) float
        Sensor-to-world rotation (the heading, the mounting yaw, pitch and roll).
    """

    sensor: SensorConfig
    rings: tuple
    directions: tuple
    origin: np.ndarray
    rotation: np.ndarray

    @property
    def n_rings(self) -> int:
        return len(self.rings)

    @property
    def n_samples(self) -> int:
        return int(sum(len(r) for r in self.rings))

    def points(self, ring: int, ranges: np.ndarray | None = None) -> np.ndarray:
        """(n_k, 3) float: world points (m) of ring ``ring``'s ``ranges`` (default its
        measured ones); non-finite ranges give non-finite points."""
        scan = self.rings[ring]
        r = scan.ranges if ranges is None else np.asarray(ranges, dtype=np.float64)
        if r.shape != (len(scan),):
            raise ValueError(f"ranges must be ({len(scan)},) like ring {ring}, got {r.shape}")
        with np.errstate(invalid="ignore"):
            return self.origin[None, :] + r[:, None] * self.directions[ring]

    def sample_times(self, ring: int) -> np.ndarray:
        """(n_k,) float: time of each sample from the sweep's first (s): azimuth swept / (2π rate)."""
        scan = self.rings[ring]
        return np.arange(len(scan)) * (scan.angle_increment / (2.0 * math.pi * self.sensor.rate_hz))

    def point_cloud(self, frame: str = "sensor", keep_invalid: bool = False) -> np.ndarray:
        """The sweep as a ``sensor_msgs/PointCloud2``-shaped structured array.

        Parameters
        ----------
        frame : "sensor" or "world"
            Points in the sensor frame (as a driver publishes them) or the world frame.
        keep_invalid : bool
            Keep every sample (NaN x, y, z where the range is not valid: an
            organised cloud) instead of the valid returns only (a dense one).

        Returns
        -------
        (p,) structured array of :data:`POINT_FIELDS`, ring-major, samples in
        azimuth order within a ring.
        """
        if frame not in ("sensor", "world"):
            raise GradedgeError(f"point cloud frame must be 'sensor' or 'world', got {frame!r}")
        parts = []
        for k, scan in enumerate(self.rings):
            valid = scan.valid
            keep = np.ones(len(scan), bool) if keep_invalid else valid
            d = self.directions[k][keep]
            if frame == "sensor":
                d = d @ self.rotation  # world -> sensor: R^T d, row-wise
                base = np.zeros(3)
            else:
                base = self.origin
            r = np.where(valid, scan.ranges, np.nan)[keep]
            out = np.empty(int(np.count_nonzero(keep)), dtype=POINT_FIELDS)
            xyz = base[None, :] + r[:, None] * d
            out["x"], out["y"], out["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
            amp = scan.intensities if scan.intensities is not None else np.zeros(len(scan))
            out["intensity"] = np.where(valid, amp, 0.0)[keep]
            out["ring"] = k
            out["time"] = self.sample_times(k)[keep]
            parts.append(out)
        return np.concatenate(parts) if parts else np.empty(0, POINT_FIELDS)


class MultiBeamLadar:
    """A simulated ladar of several rings (:mod:`gradedge.sim.sensors`).

    ``MultiBeamLadar("vlp16")``, ``MultiBeamLadar(sensor_config)``, or a dict for
    :meth:`SensorConfig.from_dict`.
    """

    def __init__(self, config: SensorConfig | str | dict):
        if isinstance(config, str):
            config = sensor_preset(config)
        elif isinstance(config, dict):
            config = SensorConfig.from_dict(config)
        elif not isinstance(config, SensorConfig):
            raise SensorError(f"sensor must be a preset name, a dict or a SensorConfig, got {type(config).__name__}")
        self.config = config
        # One Ladar per ring: its bearings, sub-ray offsets and combined-range model.
        self._rings = [Ladar(config.ring(k)) for k in range(config.n_rings)]

    def _ring_directions(self, k: int, heading: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, y, z ((m, n) float each, sub-ray-major) of ring ``k``'s unit directions, world frame."""
        c, lad = self.config, self._rings[k]
        if c.level:
            # a cone about +z: exactly gradedge.sim.Ladar's rotation, the mounting yaw added to the heading
            dx, dy, dz = lad._rotated(heading + c.mount_yaw)
            return dx, dy, np.full_like(dx, dz)
        e = c.elevations[k]
        ce, se = math.cos(e), math.sin(e)
        d = np.stack([ce * lad._cos0, ce * lad._sin0, np.full_like(lad._cos0, se)], axis=-1)  # (m, n, 3) sensor
        R = rot_z(heading) @ c.mount_rotation()
        if c.tilts is not None:
            R = R @ rot_y(c.tilts[k])
        w = d @ R.T
        return w[..., 0], w[..., 1], w[..., 2]

    def origin(self, world, pose) -> np.ndarray:
        """(3,) float: the sensor's world position at vehicle pose ``(x, y, heading)``."""
        x, y, h = Ladar._pose(pose)
        c = self.config
        ch, sh = math.cos(h), math.sin(h)
        return np.array([x + ch * c.mount_x - sh * c.mount_y, y + sh * c.mount_x + ch * c.mount_y,
                         c.height_for(world.scene)])

    def _plan(self, heading: float):
        planned, blocks = [], []
        for k in range(self.config.n_rings):
            dx, dy, dz = self._ring_directions(k, heading)
            m, n = dx.shape
            dirs = np.empty((n, m, 3))
            dirs[..., 0], dirs[..., 1], dirs[..., 2] = dx.T, dy.T, dz.T
            planned.append((dx, dy, dz))
            blocks.append(dirs.reshape(-1, 3))
        return planned, np.concatenate(blocks)

    def rays(self, world, pose) -> tuple[np.ndarray, np.ndarray]:
        """The rays :meth:`sweep` casts from ``pose``: origin (3,) and unit directions
        ((N, 3), ring-major; within a ring ray ``i m + j`` is sub-ray j of sample i)."""
        return self.origin(world, pose), self._plan(Ladar._pose(pose)[2])[1]

    def sweep(self, world, pose, rng: np.random.Generator | None = None) -> Sweep:
        """One turn from vehicle pose ``(x, y, heading)`` (m, m, rad); ``rng`` the only
        randomness (None for ideal noise).  :class:`gradedge.sim.PoseError` if the sensor is
        inside an object.  The same as ``measure(geometry(world, pose), rng)``."""
        if rng is not None:  # a wrong type before the cast (None: the draw says, after the pose's own checks)
            self._rings[0].config.noise.check_rng(rng)
        return self._measure(self.geometry(world, pose), rng, copy=False)  # the geometry is dropped: no copies

    def geometry(self, world, pose) -> "SweepGeometry":
        """The cast and each ring's phasor sum from ``pose``, everything before the noise
        (:meth:`gradedge.sim.Ladar.geometry`, ring by ring).  Deterministic: realisations of
        one pose differ only in :meth:`measure`'s draws."""
        c = self.config
        x, y, heading = Ladar._pose(pose)
        origin = self.origin(world, pose)
        inside = world.inside(origin)
        if inside >= 0:
            o = world.scene.objects[inside]
            raise PoseError(f"sensor {c.name!r} at ({origin[0]:g}, {origin[1]:g}, {origin[2]:g}) m is inside object "
                            f"{o.name!r} ({o.kind}) of scene {world.scene.name!r}")
        planned, dirs = self._plan(heading)
        hits = world.cast(origin, dirs, c.range_max, normals=True)
        rings, axes = [], []
        start = 0
        refl = world.scene.reflectances
        for k, (dx, dy, dz) in enumerate(planned):
            m, n = dx.shape
            stop = start + m * n
            r = np.ascontiguousarray(hits.distance[start:stop].reshape(n, m).T)
            obj = np.ascontiguousarray(hits.object_id[start:stop].reshape(n, m).T)
            nrm = hits.normal[start:stop].reshape(n, m, 3).transpose(1, 0, 2)
            start = stop
            rings.append(_ring_geometry(self._rings[k], refl, r, obj, nrm, dx, dy, dz, (x, y, heading), origin,
                                        world.scene))
            ax = self._rings[k]._axis
            axes.append(np.column_stack([dx[ax], dy[ax], dz[ax]]))
        return SweepGeometry(pose=(x, y, heading), origin=origin, rotation=rot_z(heading) @ c.mount_rotation(),
                             rings=tuple(rings), directions=tuple(axes), scene=world.scene, config=c)

    def measure(self, geometry: "SweepGeometry", rng: np.random.Generator | None = None) -> Sweep:
        """Each ring's noise from ``rng`` (ring 0 first) on a :meth:`geometry` of this
        sensor, and the sweep.  ``geometry`` is not changed: the sweep owns copies."""
        return self._measure(geometry, rng, copy=True)

    def _measure(self, geometry: "SweepGeometry", rng, copy: bool) -> Sweep:
        c, g = self.config, geometry
        if g.config is not c and g.config != c:
            raise ValueError("measure: this geometry was cast by a sensor of another config (MultiBeamLadar.geometry "
                             "of the same sensor measures it)")
        keep = np.copy if copy else (lambda a: a)
        x, y, heading = g.pose
        meta_sensor = c.to_dict()
        scene = g.scene
        rings = []
        for k, ring in enumerate(g.rings):
            measured, var = measure_returns(self._rings[k].config, ring.combined_range.copy(),
                                            ring.amplitude, rng)
            meta = {
                "simulator": "sim.MultiBeamLadar", "scene": scene.name, "sensor": meta_sensor,
                "ring": k, "ring_elevation": c.elevations[k], "ring_tilt": 0.0 if c.tilts is None else c.tilts[k],
                "sensor_height": float(g.origin[2]), "full_sweep": c.ring(k).full_sweep,
                "object_names": [o.name for o in scene.objects], "object_labels": scene.labels,
            }
            # bearings relative to the vehicle's heading: the mounting yaw turns them
            rings.append(Scan(ranges=measured, variances=var, angle_min=c.angle_min + c.mount_yaw,
                              angle_increment=c.azimuth_increments[k], range_min=c.range_min, range_max=c.range_max,
                              intensities=keep(ring.amplitude), pose=(x, y, heading), origin=tuple(g.origin),
                              elevation=c.elevations[k], true_range=keep(ring.true_range),
                              object_id=keep(ring.object_id), hit_normal=keep(ring.hit_normal),
                              incidence=keep(ring.incidence), scan_time=1.0 / c.rate_hz,
                              time_increment=c.azimuth_increments[k] / (2.0 * math.pi * c.rate_hz), meta=meta))
        return Sweep(sensor=c, rings=tuple(rings), directions=tuple(keep(d) for d in g.directions),
                     origin=keep(g.origin), rotation=keep(g.rotation))


@dataclass(frozen=True, eq=False)
class SweepGeometry:
    """One turn of a :class:`MultiBeamLadar` from one pose before its noise
    (:meth:`MultiBeamLadar.geometry`): ``rings`` holds each ring's
    :class:`gradedge.sim.ladar.ScanGeometry` (its ``pose``, ``origin`` and ``scene`` those
    of the sweep, its ``config`` the ring's); ``directions``, ``origin`` and ``rotation`` as
    :class:`Sweep` has them; ``config`` the sensor's."""

    pose: tuple
    origin: np.ndarray
    rotation: np.ndarray
    rings: tuple
    directions: tuple
    scene: object
    config: object


def _ring_geometry(lad: Ladar, refl, r, obj, nrm, dx, dy, dz, pose, origin, scene) -> ScanGeometry:
    """One ring's phasor sum and truth from its cast sub-rays ((m, n) each, ``nrm``
    (m, n, 3)): :meth:`gradedge.sim.Ladar.geometry`'s model step for step."""
    m, n = r.shape
    hit = obj >= 0
    ax = lad._axis
    cos = -(nrm[..., 0] * dx + nrm[..., 1] * dy + nrm[..., 2] * dz)
    cos_inc = np.where(hit, np.minimum(np.maximum(cos, 0.0), 1.0), 0.0)
    a = (refl / m)[obj] * cos_inc / (r * r)
    r_comb, amp = combine_returns(r, a, hit, lad._k)
    true_range = r[ax].copy()
    with np.errstate(invalid="ignore"):
        incidence = np.where(hit[ax], np.arccos(cos_inc[ax]), np.nan)
    normal = np.where(hit[ax][:, None], nrm[ax], np.nan)
    return ScanGeometry(pose=pose, origin=origin, combined_range=r_comb, amplitude=amp, true_range=true_range,
                        incidence=incidence, object_id=obj[ax].astype(np.int64), hit_normal=normal, scene=scene,
                        config=lad.config)


# --------------------------------------------------------------------------- bags
def _rosbags():
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover - rosbags is in the dev extra
        raise GradedgeError("writing ROS bags needs the optional 'rosbags' package: pip install 'gradedge[ros]'") \
            from exc
    return Stores, get_typestore


def write_pointcloud_bag(path, sweeps, *, topic: str = "/points", frame_id: str = "lidar", version: int = 2,
                         frame: str = "sensor") -> int:
    """Write sweeps as ``sensor_msgs/PointCloud2`` messages (:meth:`Sweep.point_cloud`, dense);
    return how many.

    ``version=2`` writes a ROS 2 bag directory (sqlite3), ``version=1`` a ROS 1 bag
    (``path`` ending in ``.bag``).  The path must not exist.  Sweep ``k`` is stamped
    ``k / rate_hz`` (s).
    """
    Stores, get_typestore = _rosbags()
    if Path(path).exists():
        raise GradedgeError(f"bag {str(path)!r} exists already: give a new path")
    if version == 1:
        from rosbags.rosbag1 import Writer

        typestore = get_typestore(Stores.ROS1_NOETIC)
        writer, serialize = Writer(Path(path)), typestore.serialize_ros1
    elif version == 2:
        from rosbags.rosbag2 import Writer

        typestore = get_typestore(Stores.ROS2_HUMBLE)
        writer, serialize = Writer(Path(path), version=9), typestore.serialize_cdr
    else:
        raise GradedgeError(f"bag version must be 1 or 2, got {version!r}")
    T = typestore.types
    PointCloud2, PointField = T[POINTCLOUD2], T["sensor_msgs/msg/PointField"]
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    has_seq = "seq" in Header.__dataclass_fields__
    fields = [PointField(name=name, offset=POINT_FIELDS.fields[name][1],
                         datatype=_DATATYPE[POINT_FIELDS.fields[name][0]], count=1) for name in POINT_FIELDS.names]
    count = 0
    with writer:
        conn = writer.add_connection(topic, POINTCLOUD2, typestore=typestore)
        for k, sw in enumerate(sweeps):
            cloud = sw.point_cloud(frame=frame)
            stamp = k / sw.sensor.rate_hz
            sec = int(math.floor(stamp))
            nanosec = min(int(round((stamp - sec) * 1e9)), 999_999_999)
            header = Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id, **({"seq": k} if has_seq else {}))
            msg = PointCloud2(header=header, height=1, width=cloud.shape[0], fields=fields, is_bigendian=False,
                              point_step=POINT_FIELDS.itemsize, row_step=POINT_FIELDS.itemsize * cloud.shape[0],
                              data=np.frombuffer(cloud.tobytes(), dtype=np.uint8), is_dense=True)
            writer.write(conn, sec * 1_000_000_000 + nanosec, serialize(msg, POINTCLOUD2))
            count += 1
    return count


def read_pointcloud_bag(path, topic: str = "/points") -> list[np.ndarray]:
    """The ``sensor_msgs/PointCloud2`` messages of ``topic`` as (p,) arrays of :data:`POINT_FIELDS`
    (ROS 1 or ROS 2 bag).  A message whose fields are not that layout is an error."""
    Stores, get_typestore = _rosbags()
    from rosbags.highlevel import AnyReader

    out = []
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.LATEST)) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            raise GradedgeError(f"bag {str(path)!r} has no topic {topic!r}; it has "
                                f"{', '.join(sorted({c.topic for c in reader.connections})) or 'none'}")
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            layout = [(f.name, f.offset, f.datatype) for f in msg.fields]
            want = [(n, POINT_FIELDS.fields[n][1], _DATATYPE[POINT_FIELDS.fields[n][0]]) for n in POINT_FIELDS.names]
            if layout != want or msg.point_step != POINT_FIELDS.itemsize:
                raise GradedgeError(f"bag {str(path)!r} topic {topic!r}: point layout {layout} is not {want}")
            out.append(np.frombuffer(bytes(msg.data), dtype=POINT_FIELDS).copy())
    return out
