"""Reading a bag with poses: fr079 written as a ROS 1 and a ROS 2 bag, read back.

Usage: ``.venv/bin/python benchmarks/bag_poses.py [--log PATH] [--repeat N]``

Writes fr079's 1464 scans (360 readings) as ``sensor_msgs/LaserScan`` at 10 Hz with
the robot's VERTEX2 poses as ``nav_msgs/Odometry`` at 20 Hz (the scan poses and
midpoints between them) and the same poses as ``/tf`` (odom -> base_link, with
base_link -> laser on ``/tf_static``), into a temporary folder; then prints, for each
bag kind and pose source, the time to stream every scan through
``gradedge.io.RosbagReader`` (best and median of ``--repeat``) and the largest
difference between an interpolated pose and the VERTEX2 pose of that scan (they
coincide at the scan stamps, so it should be rounding).  Timings on a shared 2-core
machine vary ±30 %.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

_here = Path(__file__).resolve().parent
sys.path[:] = [q for q in sys.path if Path(q or ".").resolve() != _here]

import numpy as np  # noqa: E402

import gradedge.io as gio  # noqa: E402

_DEFAULT_LOG = _here.parent.parent / "shared" / "data" / "fr079" / "fr079.log"
_TF = "geometry_msgs/TransformStamped[] transforms\n"


def _write(path: Path, version: int, scans) -> float:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if version == 1:
        from rosbags.rosbag1 import Writer

        store = get_typestore(Stores.ROS1_NOETIC)
        store.register(get_types_from_msg(_TF, "tf2_msgs/msg/TFMessage"))
        writer, serialize = Writer(path), store.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer

        store = get_typestore(Stores.ROS2_HUMBLE)
        writer, serialize = Writer(path, version=9), store.serialize_cdr
    T = store.types
    has_seq = "seq" in T["std_msgs/msg/Header"].__dataclass_fields__

    def header(t, frame):
        sec = int(t)
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9))),
                                        frame_id=frame, **({"seq": 0} if has_seq else {}))

    def quat(yaw):
        return T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def transform(t, parent, child, x, y, yaw):
        return T["geometry_msgs/msg/TransformStamped"](
            header=header(t, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0),
                                                       rotation=quat(yaw)))

    cov = np.zeros(36)
    zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    t0 = time.perf_counter()
    with writer:
        c_scan = writer.add_connection("/scan", gio.LASERSCAN, typestore=store)
        c_odom = writer.add_connection("/odom", gio.ODOMETRY, typestore=store)
        c_tf = writer.add_connection("/tf", gio.TFMESSAGE, typestore=store)
        c_static = writer.add_connection("/tf_static", gio.TFMESSAGE, typestore=store)
        writer.write(c_static, 0, serialize(T[gio.TFMESSAGE](transforms=[transform(0.0, "base_link", "laser", -0.04,
                                                                                   0.0, 0.0)]), gio.TFMESSAGE))
        poses = [s.pose for s in scans]
        for k, scan in enumerate(scans):
            t = 1.0 + 0.1 * k
            nxt = poses[min(k + 1, len(poses) - 1)]
            mid = ((poses[k][0] + nxt[0]) / 2, (poses[k][1] + nxt[1]) / 2,
                   poses[k][2] + math.remainder(nxt[2] - poses[k][2], math.tau) / 2)
            for dt, pose in ((0.0, poses[k]), (0.05, mid)):
                ns = int(round((t + dt) * 1e9))
                odom = T[gio.ODOMETRY](
                    header=header(t + dt, "odom"), child_frame_id="base_link",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=pose[0], y=pose[1], z=0.0), orientation=quat(pose[2])),
                        covariance=cov),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](
                        twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=cov))
                writer.write(c_odom, ns, serialize(odom, gio.ODOMETRY))
                tf = T[gio.TFMESSAGE](transforms=[transform(t + dt, "odom", "base_link", *pose)])
                writer.write(c_tf, ns, serialize(tf, gio.TFMESSAGE))
            n = len(scan)
            ranges = np.where(np.isinf(scan.ranges), 81.91, scan.ranges).astype(np.float32)
            msg = T[gio.LASERSCAN](header=header(t, "laser"), angle_min=scan.angle_min,
                                   angle_max=scan.angle_min + (n - 1) * scan.angle_increment,
                                   angle_increment=scan.angle_increment, time_increment=0.0, scan_time=0.1,
                                   range_min=0.0, range_max=50.0, ranges=ranges, intensities=np.zeros(0, np.float32))
            writer.write(c_scan, int(round(t * 1e9)), serialize(msg, gio.LASERSCAN))
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", type=Path, default=_DEFAULT_LOG)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    scans = list(gio.CarmenReader(args.log, poses="logged"))
    truth = np.array([s.pose for s in scans])
    print(f"{args.log}: {len(scans)} scans of {len(scans[0])} readings")
    with tempfile.TemporaryDirectory(prefix="gradedge-bench-") as tmp:
        for version in (1, 2):
            path = Path(tmp) / ("fr079.bag" if version == 1 else "fr079")
            written = _write(path, version, scans)
            print(f"ROS {version} bag written in {written:.2f} s")
            for topic in ("none", "/odom", "/tf"):
                times = []
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    got = list(gio.RosbagReader(path, pose_topic=topic))
                    times.append(time.perf_counter() - t0)
                best = min(times)
                line = (f"  poses {topic:6s}: {len(got)} scans, best {best:.2f} s, median {statistics.median(times):.2f} s"
                        f" -> {len(got) / best:,.0f} scans/s")
                if topic != "none":
                    est = np.array([s.pose for s in got])
                    dxy = np.abs(est[:, :2] - truth[:, :2]).max()
                    dyaw = np.abs(np.remainder(est[:, 2] - truth[:, 2] + math.pi, math.tau) - math.pi).max()
                    line += f"; max pose error {dxy:.1e} m, {dyaw:.1e} rad"
                print(line)


if __name__ == "__main__":
    main()
