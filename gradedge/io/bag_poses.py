"""Poses for the scans of a ROS bag: odometry or the ``/tf`` chain from the scan's
frame to the root (``/tf_static`` for the fixed part), interpolated to each scan's
stamp; see :mod:`gradedge.io.rosbag` for the rules."""

from __future__ import annotations

import math
from pathlib import Path

from gradedge.io.bag_access import NO_POSES, ODOMETRY, TFMESSAGE, bag_messages, bag_path, failure, open_bag
from gradedge.io.base import LogError, ReadStats
from gradedge.io.poses import PoseTrack, compose, yaw_of_quaternion

__all__ = ["pose_topics", "pose_topic_types", "choose_pose_topic", "is_static", "finite", "header_stamp", "planar", "Placer",
           "load_placer", "time_range"]

def is_static(name: str) -> bool:
    return name.rstrip("/").endswith("tf_static")


def pose_topic_types(reader) -> dict[str, str]:
    return {name: info.msgtype for name, info in sorted(reader.topics.items())
            if info.msgtype == ODOMETRY or (info.msgtype == TFMESSAGE and not is_static(name))}


def pose_topics(path) -> dict[str, str]:
    """The bag's pose topics (``nav_msgs/Odometry``, and ``tf2_msgs/TFMessage`` other
    than ``*tf_static``), each with its message type."""
    reader, _ = open_bag(bag_path(path))
    try:
        return pose_topic_types(reader)
    finally:
        reader.close()


def choose_pose_topic(path: Path, reader, pose_topic: str | None) -> tuple[str | None, str | None]:
    """``(topic, note)``: the pose topic to read, or None with the reason why not."""
    candidates = pose_topic_types(reader)
    listing = ", ".join(f"{n} ({t})" for n, t in candidates.items()) or "none"
    if pose_topic == NO_POSES:
        return None, "pose topic 'none' asked: poses not read"
    if pose_topic is not None:
        if pose_topic not in candidates:
            other = reader.topics.get(pose_topic)
            why = ("not in the bag" if other is None else
                   f"has type {other.msgtype}, not {ODOMETRY} or {TFMESSAGE} (other than *tf_static)")
            raise LogError(path, None, f"pose topic {pose_topic!r} {why}; pose topics: {listing}", record=pose_topic)
        return pose_topic, None
    if len(candidates) > 1:
        raise LogError(path, None, f"several pose topics, choose one with pose_topic= (--pose-topic; 'none' for no "
                                   f"poses): {listing}")
    if not candidates:
        found = ", ".join(f"{n} ({i.msgtype})" for n, i in sorted(reader.topics.items())) or "none"
        return None, f"no pose topic in the bag ({ODOMETRY}, or {TFMESSAGE} on /tf); topics: {found}"
    return next(iter(candidates)), None


def finite(values, bad, names) -> tuple[float, ...]:
    out = []
    for value, name in zip(values, names):
        v = float(value)
        if not math.isfinite(v):
            raise bad(name, f"must be finite, got {v}")
        out.append(v)
    return tuple(out)


def header_stamp(header, bad) -> float:
    sec, nanosec = finite((header.stamp.sec, header.stamp.nanosec), bad, ("header.stamp.sec", "header.stamp.nanosec"))
    return sec + 1e-9 * nanosec


def planar(translation, rotation, bad, prefix: str) -> tuple[tuple[float, float, float], float]:
    """``((x, y, yaw), z)`` of a 3-D pose (a Point/Vector3 and a Quaternion)."""
    x, y, z = finite((translation.x, translation.y, translation.z), bad,
                      (f"{prefix}.x", f"{prefix}.y", f"{prefix}.z"))
    q = finite((rotation.x, rotation.y, rotation.z, rotation.w), bad,
                tuple(f"orientation.{c}" for c in "xyzw"))
    if not sum(v * v for v in q) > 1e-12:
        raise bad("orientation", f"not a rotation: quaternion {q}")
    return (x, y, yaw_of_quaternion(*q)), z


class Placer:
    """Puts a scan (frame, stamp) into the world: robot pose, laser origin, yaw offset.

    ``edges`` maps a child frame to ``(parent, track or static pose, static z)``;
    dynamic edges have a :class:`PoseTrack`.
    """

    def __init__(self, source: str, topic: str, edges: dict, robot_default: str | None):
        self.source, self.topic, self.edges, self.robot_default = source, topic, edges, robot_default
        self._chains: dict[str, tuple] = {}

    def chain(self, frame: str):
        """``(dynamic, static, frames, note)`` for a scan frame: the dynamic edges root ->
        robot (top first), the static edges robot -> laser (top first), the frames
        walked, a note; raises KeyError with a reason when the frame cannot be placed."""
        if frame in self._chains:
            return self._chains[frame]
        walk, seen, f = [], set(), frame
        while f in self.edges and f not in seen:
            seen.add(f)
            walk.append(f)
            f = self.edges[f][0]
        if f in seen:
            raise KeyError(f"the transforms form a loop through {f!r}")
        note = None
        dynamic_at = [i for i, child in enumerate(walk) if isinstance(self.edges[child][1], PoseTrack)]
        if not dynamic_at:
            if self.robot_default is None:
                frames = ", ".join(sorted(self.edges)) or "none"
                raise KeyError(f"frame {frame!r} is not moved by any transform of {self.topic} (child frames: "
                               f"{frames}), and they do not end in one robot frame")
            note = (f"frame {frame!r} is not linked to {self.robot_default!r} by the transforms: "
                    f"placed at {self.robot_default!r}")
            result = self.chain(self.robot_default)
            result = (result[0], (), result[2], note)
            self._chains[frame] = result
            return result
        first = dynamic_at[0]
        static = tuple(reversed(walk[:first]))  # robot -> laser, top first
        dynamic = tuple(reversed(walk[first:]))  # root -> robot, top first
        frames = (f, *dynamic, *static)
        result = (dynamic, static, frames, note)
        self._chains[frame] = result
        return result

    def place(self, frame: str, stamp: float):
        """``(pose, origin, yaw_offset, frames, note)`` at ``stamp``, or None when a
        dynamic edge has no pose there; KeyError when the frame cannot be placed."""
        dynamic, static, frames, note = self.chain(frame)
        robot = (0.0, 0.0, 0.0)
        for child in dynamic:
            edge = self.edges[child][1].at(stamp)
            if edge is None:
                return None
            robot = compose(robot, edge)
        laser, z = (0.0, 0.0, 0.0), 0.0
        for child in static:
            laser = compose(laser, self.edges[child][1])
            z += self.edges[child][2]
        x, y, _ = compose(robot, laser)
        return robot, (x, y, z), laser[2], frames, note


def load_placer(path: Path, reader, topic: str, stats: ReadStats, lenient: bool, AnyReaderError) -> Placer:
    """Read the pose topic and every ``*tf_static`` topic into a :class:`Placer`."""
    msgtype = reader.topics[topic].msgtype
    statics = [name for name, info in sorted(reader.topics.items()) if info.msgtype == TFMESSAGE and is_static(name)]
    wanted = {topic, *statics}
    connections = [c for c in reader.connections if c.topic in wanted]
    samples: dict[str, tuple[str, list, list]] = {}  # child -> (parent, stamps, poses) of dynamic edges
    static: dict[str, tuple[str, tuple, float]] = {}
    numbers = dict.fromkeys(wanted, 0)
    frames: dict[str, str] = {}  # odometry: frame_id and child_frame_id of the first message
    for connection, _, raw in bag_messages(path, reader, connections, stats, lenient, topic, lambda: numbers[topic]):
        name = connection.topic
        numbers[name] += 1
        number = numbers[name]

        def bad(field: str, reason: str, name=name, number=number) -> LogError:
            return LogError(path, number, reason, record=name, field=field)

        try:
            try:
                msg = reader.deserialize(raw, connection.msgtype)
            except Exception as exc:  # noqa: BLE001 - see failure
                raise bad("message", f"cannot deserialise: {failure(exc)}") from None
            if name == topic and msgtype == ODOMETRY:
                parent, child = str(msg.header.frame_id).lstrip("/"), str(msg.child_frame_id).lstrip("/")
                if not frames:
                    frames.update(parent=parent, child=child)
                elif (parent, child) != (frames["parent"], frames["child"]):
                    raise bad("child_frame_id", f"pose of {child!r} in {parent!r}, but the first message gave "
                                                f"{frames['child']!r} in {frames['parent']!r}")
                pose, _ = planar(msg.pose.pose.position, msg.pose.pose.orientation, bad, "position")
                entry = samples.setdefault(child, (parent, [], []))
                entry[1].append(header_stamp(msg.header, bad))
                entry[2].append(pose)
                continue
            parsed = []
            for j, tf in enumerate(msg.transforms):
                def bad_j(field: str, reason: str, j=j) -> LogError:
                    return bad(f"transforms[{j}].{field}", reason)

                parent, child = str(tf.header.frame_id).lstrip("/"), str(tf.child_frame_id).lstrip("/")
                if not parent or not child or parent == child:
                    raise bad_j("child_frame_id", f"need two different frames, got {parent!r} -> {child!r}")
                pose, z = planar(tf.transform.translation, tf.transform.rotation, bad_j, "translation")
                parsed.append((parent, child, header_stamp(tf.header, bad_j), pose, z))
            for parent, child, stamp, pose, z in parsed:
                known = static.get(child, samples.get(child))
                if known is not None and known[0] != parent:
                    raise bad("transforms", f"frame {child!r} has two parents: {known[0]!r} and {parent!r}")
                if name == topic:
                    if child in static:
                        raise bad("transforms", f"frame {child!r} is moved by {topic} and static on a tf_static topic")
                    entry = samples.setdefault(child, (parent, [], []))
                    entry[1].append(stamp)
                    entry[2].append(pose)
                else:
                    if child in samples:
                        raise bad("transforms", f"frame {child!r} is static here and moved by {topic}")
                    static.setdefault(child, (parent, pose, z))
        except LogError as error:
            if not lenient:
                raise
            stats.skip(error)
    if not samples:
        raise LogError(path, None, f"no usable pose on {topic} ({numbers[topic]} messages, {stats.skipped} bad "
                                   f"messages skipped)", record=topic)
    edges: dict = {child: (parent, pose, z) for child, (parent, pose, z) in static.items()}
    for child, (parent, stamps, poses) in samples.items():
        track, repeated = PoseTrack.from_samples(stamps, poses)
        if repeated:  # the first pose of a stamp is kept: say how many others were not
            stats.ignored[f"{topic} ({child}): pose at a repeated stamp"] = repeated
        edges[child] = (parent, track, 0.0)
    parents = {parent for parent, _, _ in samples.values()}
    leaves = [child for child in samples if child not in parents]
    return Placer(str(path), topic, edges, leaves[0] if len(leaves) == 1 else None)


def time_range(placer: Placer | None) -> str:
    if placer is None:
        return "no poses"
    return "; ".join(f"{child}: {edge[1].start:.9f} to {edge[1].end:.9f} s" for child, edge in placer.edges.items()
                     if isinstance(edge[1], PoseTrack)) or "none"
