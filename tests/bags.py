"""Small ROS 1 / ROS 2 bags written with rosbags for the tests: LaserScans of a known
room seen by a robot on a known straight-line trajectory, with its poses on
``/odom`` (nav_msgs/Odometry) or ``/tf`` (tf2_msgs/TFMessage), the laser mounting on
``/tf_static``.

The trajectory is linear in time (x, y and yaw), so the readers' interpolation
(linear in x, y, shortest arc in yaw) must give the construction exactly; its yaw
crosses ±π on the way, which catches interpolation along the long arc.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tests.helpers import ray_polygon

#: The room (open along its top edge: no returns there) and a pillar, as in tests/integration/test_real.py,
#: turned so that a robot heading near ±π sees it.
ROOM = -np.array([[-3.0, 8.0], [-3.0, -4.0], [14.0, -4.0], [14.0, 8.0]])
PILLAR = -np.array([[4.0, 2.0], [5.0, 2.0], [5.0, 3.0], [4.0, 3.0]])
GAMMA = math.pi / 180.0
N_BEAMS = 181
#: base_link -> laser: x, y, yaw, z (m, m, rad, m)
MOUNT = (0.12, -0.03, 0.05, 0.3)
TFMESSAGE_MSG = "geometry_msgs/TransformStamped[] transforms\n"


def truth(t: float) -> tuple[float, float, float]:
    """The robot's pose at time t (s): 2.5 m/s along -x, y drifting, yaw through ±π."""
    return (-2.5 * t, 0.1 * t, math.remainder(math.pi - 0.15 + 0.2 * t, math.tau))


def laser_pose(t: float) -> tuple[float, float, float]:
    x, y, yaw = truth(t)
    c, s = math.cos(yaw), math.sin(yaw)
    return (x + c * MOUNT[0] - s * MOUNT[1], y + s * MOUNT[0] + c * MOUNT[1], yaw + MOUNT[2])


def ranges_at(t: float, rng) -> np.ndarray:
    """A 181-beam scan from the laser's pose at t (bearings -π/2 … π/2 in the laser frame)."""
    x, y, yaw = laser_pose(t)
    world = yaw - math.pi / 2 + GAMMA * np.arange(N_BEAMS)
    r = np.minimum(ray_polygon(ROOM, (x, y), world, closed=False), ray_polygon(PILLAR, (x, y), world))
    return np.where(np.isfinite(r), np.round(r + rng.normal(0.0, 0.01, r.size), 2), np.inf)


@dataclass
class BagPlan:
    """What a test bag holds (times in s)."""

    scan_times: list = field(default_factory=lambda: [0.05 + 0.1 * k for k in range(24)])
    pose_times: list = field(default_factory=lambda: [0.07 * k for k in range(36)])  # 0 … 2.45 s
    poses: str = "odom"  # "odom", "tf", "none" or "both"
    static: bool = True  # base_link -> laser on /tf_static
    map_frame: bool = False  # /tf also has map -> odom (constant offset, sampled like odom)
    frame_id: str = "laser"


MAP_OFFSET = (1.0, -2.0, 0.3)


def _stamp(store, t):
    sec = int(math.floor(t))
    return store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9)))


def _quat(store, yaw):
    return store.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _header(store, t, frame, seq=0):
    Header = store.types["std_msgs/msg/Header"]
    extra = {"seq": seq} if "seq" in Header.__dataclass_fields__ else {}
    return Header(stamp=_stamp(store, t), frame_id=frame, **extra)


def _transform(store, t, parent, child, x, y, yaw, z=0.0):
    T = store.types
    return T["geometry_msgs/msg/TransformStamped"](
        header=_header(store, t, parent), child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z),
                                                   rotation=_quat(store, yaw)))


def odometry(store, t, pose, *, frame="odom", child="base_link"):
    T = store.types
    cov = np.zeros(36)
    P = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=pose[0], y=pose[1], z=0.0),
                                    orientation=_quat(store, pose[2]))
    V3 = T["geometry_msgs/msg/Vector3"]
    return T["nav_msgs/msg/Odometry"](
        header=_header(store, t, frame), child_frame_id=child,
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=P, covariance=cov),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=V3(x=0.0, y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=0.0)),
            covariance=cov))


def tf_message(store, transforms):
    return store.types["tf2_msgs/msg/TFMessage"](transforms=transforms)


def laserscan(store, t, ranges, *, frame="laser", angle_increment=GAMMA, angle_min=-math.pi / 2,
              range_min=0.0, range_max=50.0):
    n = len(ranges)
    return store.types["sensor_msgs/msg/LaserScan"](
        header=_header(store, t, frame), angle_min=angle_min, angle_max=angle_min + (n - 1) * angle_increment,
        angle_increment=angle_increment, time_increment=0.0, scan_time=0.1, range_min=range_min,
        range_max=range_max, ranges=np.asarray(ranges, dtype=np.float32), intensities=np.zeros(0, np.float32))


class BagWriter:
    """One bag of either version: ``add(topic, msgtype, t, msg)`` in any order of topics;
    ``version`` 1 (``.bag``) or 2 (a folder, sqlite3; ``storage="mcap"`` for MCAP)."""

    def __init__(self, path, version, storage="sqlite3"):
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        self.version = version
        if version == 1:
            from rosbags.rosbag1 import Writer

            self.store = get_typestore(Stores.ROS1_NOETIC)
            self.store.register(get_types_from_msg(TFMESSAGE_MSG, "tf2_msgs/msg/TFMessage"))
            self.writer = Writer(path)
            self.serialize = self.store.serialize_ros1
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            self.store = get_typestore(Stores.ROS2_HUMBLE)
            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer(path, version=9, storage_plugin=plugin)
            self.serialize = self.store.serialize_cdr
        self.connections = {}

    def __enter__(self):
        self.writer.open()
        return self

    def __exit__(self, *exc):
        self.writer.close()

    def add(self, topic, msgtype, t, msg=None, raw=None):
        if topic not in self.connections:
            self.connections[topic] = self.writer.add_connection(topic, msgtype, typestore=self.store)
        data = raw if raw is not None else self.serialize(msg, msgtype)
        self.writer.write(self.connections[topic], int(round(t * 1e9)), data)


def write_bag(path, version, plan: BagPlan | None = None, *, seed=5, storage="sqlite3"):
    """Write the plan's bag; return the list of ``(stamp, ranges)`` of its scans."""
    plan = plan or BagPlan()
    rng = np.random.default_rng(seed)
    scans = [(t, ranges_at(t, rng)) for t in plan.scan_times]
    events = [(t, 0, "scan", r) for t, r in scans]
    if plan.poses in ("odom", "both"):
        events += [(t, 1, "odom", None) for t in plan.pose_times]
    if plan.poses in ("tf", "both"):
        events += [(t, 2, "tf", None) for t in plan.pose_times]
    with BagWriter(path, version, storage) as w:
        s = w.store
        if plan.static:
            x, y, yaw, z = MOUNT
            w.add("/tf_static", "tf2_msgs/msg/TFMessage", 0.0,
                  tf_message(s, [_transform(s, 0.0, "base_link", plan.frame_id, x, y, yaw, z)]))
        for t, _, kind, r in sorted(events, key=lambda e: (e[0], e[1])):
            if kind == "scan":
                w.add("/scan", "sensor_msgs/msg/LaserScan", t, laserscan(s, t, r, frame=plan.frame_id))
            elif kind == "odom":
                w.add("/odom", "nav_msgs/msg/Odometry", t, odometry(s, t, truth(t)))
            else:
                x, y, yaw = truth(t)
                if plan.map_frame:
                    # map -> odom -> base_link such that the robot sits at MAP_OFFSET ⊕ truth in map
                    tfs = [_transform(s, t, "map", "odom", *MAP_OFFSET), _transform(s, t, "odom", "base_link", x, y, yaw)]
                else:
                    tfs = [_transform(s, t, "odom", "base_link", x, y, yaw)]
                w.add("/tf", "tf2_msgs/msg/TFMessage", t, tf_message(s, tfs))
    return scans
