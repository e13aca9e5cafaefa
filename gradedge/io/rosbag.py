"""ROS 1 and ROS 2 bags: ``sensor_msgs/LaserScan`` messages in, :class:`gradedge.Scan` out.

Reading goes through the pure-Python ``rosbags`` package (the ``ros`` extra:
``pip install 'gradedge[ros]'``), imported only when a bag is opened.  A ``.bag`` file
is a ROS 1 bag; a directory (with ``metadata.yaml``) is a ROS 2 bag.

Topic: ``topic=`` picks one; without it the bag must have exactly one LaserScan topic,
else :class:`~gradedge.io.LogError` lists them (:func:`laser_topics` lists them too).

Message → Scan: ``angle_min``, ``angle_increment``, ``range_min``, ``range_max``,
``time_increment``, ``scan_time`` and ``intensities`` (when one per range) are copied;
a clockwise scan (``angle_increment < 0``) is reversed into a counter-clockwise one
(``meta["reversed"]``).  Readings at or above ``range_max`` (drivers that report "no
return" as ``range_max`` or a larger code, and REP 117 ``+inf`` itself) become ``+inf``
and are counted (``meta["no_return"]``, ``stats.no_return``); ``-inf``/``NaN`` and
readings below ``range_min`` stay as they are (invalid for the detector).  Variances
come from a :class:`~gradedge.io.VarianceModel` (LaserScan has none).

Poses
-----
A LaserScan carries none; they come from a pose topic of the bag, chosen with
``pose_topic=`` (default ``None``: the one candidate, if there is exactly one;
several are an error listing them; ``"none"`` reads no poses).  Candidates are the
``nav_msgs/Odometry`` topics and the ``tf2_msgs/TFMessage`` topics other than
``*tf_static`` (:func:`pose_topics` lists them).  Every ``*tf_static`` topic gives
static transforms (any stamp).

* **Odometry**: the pose of ``child_frame_id`` (the robot, e.g. ``base_link``) in
  ``header.frame_id`` (``odom``), at ``header.stamp``.
* **/tf**: the transforms of the topic, each an edge ``parent -> child`` sampled at
  its ``header.stamp``, with the static ones.  From the scan's ``frame_id`` the chain
  of edges is walked up to the root (``map -> odom -> base_link -> laser`` and the
  like); the robot is the child of the lowest dynamic edge on it (``base_link``).
  A scan frame that is not in the tree is placed at the robot frame when the dynamic
  edges end in one frame (``meta["pose_note"]`` says so), else it is an error.

For both, the static chain from the robot frame to the scan's ``frame_id``, when
``*tf_static`` has it, is the laser's mounting: ``Scan.origin`` is the laser's
position (z the chain's height) and its yaw is added to ``angle_min`` so that
bearings stay relative to the robot's heading, as for CARMEN logs; without it the
laser is taken to sit at the robot frame.  ``Scan.pose`` is the robot's
``(x, y, yaw)`` in the root frame at the scan's ``header.stamp``, interpolated
between the pose samples either side (:class:`~gradedge.io.poses.PoseTrack`:
linear in x, y, shortest arc in yaw; each dynamic edge of a chain interpolated on
its own).  Only the planar part is used: roll and pitch are dropped.  Pose messages
may come in any order (they are sorted by stamp; of two at one stamp the first
read is kept).  A scan stamped outside the time range of a pose track is dropped
and counted (``stats.dropped``); if none remains it is an error.
``meta["pose_source"]`` is ``odometry``, ``tf`` or ``none``; ``meta`` keeps
``pose_topic`` and the ``frame_id`` path used (``pose_frames``).  Without a pose
topic ``Scan.pose`` and ``Scan.origin`` are ``None`` (points in the sensor frame)
and ``meta["pose_note"]`` says why.

Bad messages (that do not deserialise, or with impossible values: zero or non-finite
increment, ``range_min >= range_max``, intensities of another length, a non-finite
pose or stamp, a scan frame the transforms do not reach) raise
:class:`~gradedge.io.LogError` naming the bag, the topic, the message number on that
topic (1-based, in ``line``) and the field; ``lenient=True`` skips and counts them.
A bag that breaks off while it is read (a damaged chunk: rosbags raises part-way)
is one LogError at the message reached; lenient mode keeps the scans before it and
sets ``stats.truncated``.  Any exception rosbags raises on a bag's bytes is taken as
the file's fault (it raises AssertionError, KeyError, UnicodeDecodeError, ... on
damaged bags, besides its own errors).
A bag with no messages on the topic is an error.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

from gradedge.io.base import MAX_ANGLE_INCREMENT, LogError, ReadStats, ScanLog, mark_no_return, shorten
from gradedge.io.poses import PoseTrack, compose, yaw_of_quaternion
from gradedge.io.variance import DEFAULT_VARIANCE, VarianceModel
from gradedge.scan import Scan

__all__ = ["RosbagReader", "read_rosbag", "write_rosbag", "laser_topics", "pose_topics", "is_rosbag", "LASERSCAN",
           "ODOMETRY", "TFMESSAGE", "NO_POSES"]

#: The message type name rosbags gives LaserScan in ROS 1 and ROS 2 bags alike.
LASERSCAN = "sensor_msgs/msg/LaserScan"
#: Pose message types: odometry, and transforms (``/tf``, ``/tf_static``).
ODOMETRY = "nav_msgs/msg/Odometry"
TFMESSAGE = "tf2_msgs/msg/TFMessage"
#: ``pose_topic`` value that reads no poses.
NO_POSES = "none"


def _rosbags():
    """Import rosbags lazily, with an error that says how to get it."""
    try:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover - rosbags is installed in dev
        raise ImportError(
            "reading ROS bags needs the optional 'rosbags' package: pip install 'gradedge[ros]'"
        ) from exc
    return AnyReader, AnyReaderError, Stores, get_typestore


def is_rosbag(path) -> bool:
    """True for a ROS 1 bag (``*.bag``) or a ROS 2 bag directory (or its ``.db3``/``.mcap``)."""
    p = Path(os.fspath(path))
    return p.suffix in (".bag", ".db3", ".mcap") or (p.is_dir() and (p / "metadata.yaml").exists())


def _bag_path(path) -> Path:
    p = Path(os.fspath(path))
    if p.suffix in (".db3", ".mcap") and (p.parent / "metadata.yaml").exists():
        return p.parent
    return p


def _open(path: Path):
    AnyReader, AnyReaderError, Stores, get_typestore = _rosbags()
    if not path.exists():
        raise LogError(path, None, "cannot open: no such file or directory")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
        reader.open()
    except Exception as exc:  # noqa: BLE001 - see _failure
        where = path / "metadata.yaml" if path.is_dir() and "yaml" in str(exc).lower() else path
        raise LogError(where, None, f"not a readable ROS bag: {_failure(exc)}") from None
    return reader, AnyReaderError


# rosbags raises what its decoders meet in a damaged file — its own errors, but also
# AssertionError, KeyError, UnicodeDecodeError, struct.error, sqlite3 errors (all seen
# on bags with a few bytes changed) — so every Exception raised while rosbags opens,
# reads or decodes the bag's bytes is taken as the file's fault, never ours.
def _failure(exc: Exception) -> str:
    """One line of at most about 200 characters: a parser's message (YAML's, for a broken
    ``metadata.yaml``) spans lines, and the error is printed as one."""
    return f"{type(exc).__name__}: {shorten(' '.join(str(exc).split()), 200)}"


def _messages(path: Path, reader, connections, stats: ReadStats, lenient: bool, record: str, count):
    """``reader.messages(connections)``, ended by a break in the bag: a LogError at the
    message ``count() + 1`` on ``record`` (strict), or, lenient, ``stats.truncated``
    and the error among the skipped lines (the messages before it are kept)."""
    it = iter(reader.messages(connections=connections))
    while True:
        try:
            item = next(it)
        except StopIteration:
            return
        except Exception as exc:  # noqa: BLE001 - see _failure
            error = LogError(path, count() + 1, f"the bag breaks off (damaged or truncated): {_failure(exc)}; "
                                                f"{count()} messages read on {record} before"
                                                + (" (kept: lenient)" if lenient else ""), record=record)
            if not lenient:
                raise error from None
            stats.truncated = True
            stats.skip(error)
            return
        yield item


def _laser_topics(reader) -> dict[str, int]:
    return {name: info.msgcount for name, info in sorted(reader.topics.items()) if info.msgtype == LASERSCAN}


def laser_topics(path) -> dict[str, int]:
    """The bag's ``sensor_msgs/LaserScan`` topics and their message counts."""
    reader, _ = _open(_bag_path(path))
    try:
        return _laser_topics(reader)
    finally:
        reader.close()


def _choose_topic(path: Path, reader, topic: str | None) -> str:
    topics = _laser_topics(reader)
    listing = ", ".join(f"{name} ({count} messages)" for name, count in topics.items()) or "none"
    if topic is not None:
        if topic not in topics:
            other = reader.topics.get(topic)
            why = "not in the bag" if other is None else f"has type {other.msgtype}, not {LASERSCAN}"
            raise LogError(path, None, f"topic {topic!r} {why}; LaserScan topics: {listing}", record=topic)
        return topic
    if not topics:
        found = ", ".join(f"{n} ({i.msgtype})" for n, i in sorted(reader.topics.items())) or "none"
        raise LogError(path, None, f"no {LASERSCAN} topic in the bag; topics: {found}")
    if len(topics) > 1:
        raise LogError(path, None, f"several LaserScan topics, choose one with topic=: {listing}")
    return next(iter(topics))


def _is_static(name: str) -> bool:
    return name.rstrip("/").endswith("tf_static")


def _pose_topics(reader) -> dict[str, str]:
    return {name: info.msgtype for name, info in sorted(reader.topics.items())
            if info.msgtype == ODOMETRY or (info.msgtype == TFMESSAGE and not _is_static(name))}


def pose_topics(path) -> dict[str, str]:
    """The bag's pose topics (``nav_msgs/Odometry``, and ``tf2_msgs/TFMessage`` other
    than ``*tf_static``), each with its message type."""
    reader, _ = _open(_bag_path(path))
    try:
        return _pose_topics(reader)
    finally:
        reader.close()


def _choose_pose_topic(path: Path, reader, pose_topic: str | None) -> tuple[str | None, str | None]:
    """``(topic, note)``: the pose topic to read, or None with the reason why not."""
    candidates = _pose_topics(reader)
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


def _finite(values, bad, names) -> tuple[float, ...]:
    out = []
    for value, name in zip(values, names):
        v = float(value)
        if not math.isfinite(v):
            raise bad(name, f"must be finite, got {v}")
        out.append(v)
    return tuple(out)


def _stamp(header, bad) -> float:
    sec, nanosec = _finite((header.stamp.sec, header.stamp.nanosec), bad, ("header.stamp.sec", "header.stamp.nanosec"))
    return sec + 1e-9 * nanosec


def _planar(translation, rotation, bad, prefix: str) -> tuple[tuple[float, float, float], float]:
    """``((x, y, yaw), z)`` of a 3-D pose (a Point/Vector3 and a Quaternion)."""
    x, y, z = _finite((translation.x, translation.y, translation.z), bad,
                      (f"{prefix}.x", f"{prefix}.y", f"{prefix}.z"))
    q = _finite((rotation.x, rotation.y, rotation.z, rotation.w), bad,
                tuple(f"orientation.{c}" for c in "xyzw"))
    if not sum(v * v for v in q) > 1e-12:
        raise bad("orientation", f"not a rotation: quaternion {q}")
    return (x, y, yaw_of_quaternion(*q)), z


class _Placer:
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


def _load_placer(path: Path, reader, topic: str, stats: ReadStats, lenient: bool, AnyReaderError) -> _Placer:
    """Read the pose topic and every ``*tf_static`` topic into a :class:`_Placer`."""
    msgtype = reader.topics[topic].msgtype
    statics = [name for name, info in sorted(reader.topics.items()) if info.msgtype == TFMESSAGE and _is_static(name)]
    wanted = {topic, *statics}
    connections = [c for c in reader.connections if c.topic in wanted]
    samples: dict[str, tuple[str, list, list]] = {}  # child -> (parent, stamps, poses) of dynamic edges
    static: dict[str, tuple[str, tuple, float]] = {}
    numbers = dict.fromkeys(wanted, 0)
    frames: dict[str, str] = {}  # odometry: frame_id and child_frame_id of the first message
    for connection, _, raw in _messages(path, reader, connections, stats, lenient, topic, lambda: numbers[topic]):
        name = connection.topic
        numbers[name] += 1
        number = numbers[name]

        def bad(field: str, reason: str, name=name, number=number) -> LogError:
            return LogError(path, number, reason, record=name, field=field)

        try:
            try:
                msg = reader.deserialize(raw, connection.msgtype)
            except Exception as exc:  # noqa: BLE001 - see _failure
                raise bad("message", f"cannot deserialise: {_failure(exc)}") from None
            if name == topic and msgtype == ODOMETRY:
                parent, child = str(msg.header.frame_id).lstrip("/"), str(msg.child_frame_id).lstrip("/")
                if not frames:
                    frames.update(parent=parent, child=child)
                elif (parent, child) != (frames["parent"], frames["child"]):
                    raise bad("child_frame_id", f"pose of {child!r} in {parent!r}, but the first message gave "
                                                f"{frames['child']!r} in {frames['parent']!r}")
                pose, _ = _planar(msg.pose.pose.position, msg.pose.pose.orientation, bad, "position")
                entry = samples.setdefault(child, (parent, [], []))
                entry[1].append(_stamp(msg.header, bad))
                entry[2].append(pose)
                continue
            parsed = []
            for j, tf in enumerate(msg.transforms):
                def bad_j(field: str, reason: str, j=j) -> LogError:
                    return bad(f"transforms[{j}].{field}", reason)

                parent, child = str(tf.header.frame_id).lstrip("/"), str(tf.child_frame_id).lstrip("/")
                if not parent or not child or parent == child:
                    raise bad_j("child_frame_id", f"need two different frames, got {parent!r} -> {child!r}")
                pose, z = _planar(tf.transform.translation, tf.transform.rotation, bad_j, "translation")
                parsed.append((parent, child, _stamp(tf.header, bad_j), pose, z))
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
    return _Placer(str(path), topic, edges, leaves[0] if len(leaves) == 1 else None)


class RosbagReader:
    """Stream the LaserScan messages of one topic of a ROS 1 or ROS 2 bag as Scans.

    Parameters
    ----------
    path : path
        ``*.bag`` (ROS 1) or a ROS 2 bag directory.
    topic : str, optional
        LaserScan topic; required when the bag has several.
    variance : VarianceModel, optional
        Default :data:`~gradedge.io.DEFAULT_VARIANCE`.
    lenient : bool
        Skip bad messages (counted in :attr:`stats`) instead of raising.

    Attributes
    ----------
    stats : ReadStats
        ``format`` is ``rosbag1``/``rosbag2``, ``laser`` the topic, ``lines`` the
        messages read; complete when the iteration ends.
    """

    def __init__(self, path, *, topic: str | None = None, pose_topic: str | None = None,
                 variance: VarianceModel | None = None, lenient: bool = False):
        if variance is None:
            variance = DEFAULT_VARIANCE
        if not isinstance(variance, VarianceModel):
            raise TypeError(f"variance must be a VarianceModel, got {type(variance).__name__}")
        if pose_topic is not None and not isinstance(pose_topic, str):
            raise TypeError(f"pose_topic must be a topic name or 'none', got {type(pose_topic).__name__}")
        self.path = _bag_path(path)
        self.topic = topic
        self.pose_topic = pose_topic
        self.variance = variance
        self.lenient = bool(lenient)
        self.stats = self._fresh_stats()

    def _fresh_stats(self) -> ReadStats:
        fmt = "rosbag1" if self.path.suffix == ".bag" else "rosbag2"
        return ReadStats(source=str(self.path), format=fmt, laser=self.topic,
                         variance_model=self.variance.to_dict())

    def __iter__(self) -> Iterator[Scan]:
        self.stats = stats = self._fresh_stats()
        reader, AnyReaderError = _open(self.path)
        try:
            topic = _choose_topic(self.path, reader, self.topic)
            stats.laser = topic
            pose_topic, pose_note = _choose_pose_topic(self.path, reader, self.pose_topic)
            stats.pose_topic = pose_topic
            placer = None
            if pose_topic is not None:
                placer = _load_placer(self.path, reader, pose_topic, stats, self.lenient, AnyReaderError)
                source = "odometry" if reader.topics[pose_topic].msgtype == ODOMETRY else "tf"
            connections = [c for c in reader.connections if c.topic == topic]
            messages = _messages(self.path, reader, connections, stats, self.lenient, topic, lambda: stats.lines)
            for number, (connection, timestamp, raw) in enumerate(messages, 1):
                stats.lines += 1
                try:
                    try:
                        msg = reader.deserialize(raw, connection.msgtype)
                    except Exception as exc:  # noqa: BLE001 - see _failure
                        raise LogError(self.path, number, f"cannot deserialise: {_failure(exc)}",
                                       record=topic) from None
                    try:
                        scan = self._scan(msg, topic, number, timestamp)
                    except LogError:
                        raise
                    except (ValueError, TypeError, AttributeError, OverflowError) as exc:
                        # what Scan or numpy refuse in a message that deserialised (ranges of
                        # another type, an angle_min + n·increment overflowing, ...)
                        raise LogError(self.path, number, f"{type(exc).__name__}: {str(exc)[:200]}",
                                       record=topic) from None
                    if placer is not None:
                        scan = self._place(scan, placer, source, pose_topic, number)
                        if scan is None:
                            stats.dropped += 1
                            continue
                    elif pose_note is not None:
                        scan.meta["pose_note"] = pose_note
                except LogError as error:
                    if not self.lenient:
                        raise
                    stats.skip(error)
                    continue
                stats.count_scan(scan, scan.meta["pose_source"])
                yield scan
        finally:
            reader.close()
        if stats.scans == 0:
            if stats.dropped:
                raise LogError(self.path, None, (
                    f"all {stats.dropped} scans on {topic} are stamped outside the time range of the poses on "
                    f"{pose_topic} ({_time_range(placer)}); {stats.skipped} bad messages skipped"), record=topic)
            raise LogError(self.path, None, f"no scans on topic {topic!r} ({stats.skipped} bad messages skipped)",
                           record=topic)

    def _place(self, scan: Scan, placer: _Placer, source: str, pose_topic: str, number: int) -> Scan | None:
        """The scan with its pose at its stamp; None when it is outside the pose range."""
        frame = str(scan.meta["frame_id"]).lstrip("/")
        try:
            placed = placer.place(frame, scan.meta["stamp"])
        except KeyError as exc:
            raise LogError(self.path, number, f"cannot place the scan with {pose_topic}: {exc.args[0]}",
                           record=scan.meta["topic"], field="header.frame_id") from None
        if placed is None:
            return None
        pose, origin, yaw_offset, frames, note = placed
        meta = dict(scan.meta, pose_source=source, pose_topic=pose_topic, pose_frames=list(frames))
        if note is not None:
            meta["pose_note"] = note
        return dataclasses.replace(scan, pose=pose, origin=origin, angle_min=scan.angle_min + yaw_offset, meta=meta)

    def _scan(self, msg, topic: str, number: int, timestamp: int) -> Scan:
        def bad(field: str, reason: str) -> LogError:
            return LogError(self.path, number, reason, record=topic, field=field)

        values = {}
        for name in ("angle_min", "angle_increment", "range_min", "range_max", "time_increment", "scan_time"):
            value = float(getattr(msg, name))
            if math.isnan(value) or (math.isinf(value) and name != "range_max"):
                raise bad(name, f"must be finite, got {value}")
            values[name] = value
        with np.errstate(invalid="ignore", over="ignore"):
            ranges = np.array(msg.ranges, dtype=np.float64)
        n = ranges.shape[0]
        if n == 0:
            raise bad("ranges", "no readings")
        increment = values["angle_increment"]
        if increment == 0.0:
            raise bad("angle_increment", "must not be 0")
        if not abs(increment) < MAX_ANGLE_INCREMENT:
            raise bad("angle_increment", f"must be below π/6 = {MAX_ANGLE_INCREMENT:.6f} rad in magnitude (the "
                                         f"detectors' geometry, Eq. 1), got {increment!r}")
        if not (0.0 <= values["range_min"] < values["range_max"]):
            raise bad("range_min", f"need 0 <= range_min < range_max, got {values['range_min']}, {values['range_max']}")
        with np.errstate(invalid="ignore", over="ignore"):
            intensities = np.array(msg.intensities, dtype=np.float64)
        if intensities.shape[0] == 0:
            intensities = None
        elif intensities.shape[0] != n:
            raise bad("intensities", f"{intensities.shape[0]} values for {n} ranges")
        angle_min = values["angle_min"]
        meta: dict[str, Any] = {}
        if increment < 0.0:
            angle_min += increment * (n - 1)
            increment = -increment
            ranges = ranges[::-1].copy()
            intensities = None if intensities is None else intensities[::-1].copy()
            meta["reversed"] = True
        no_return = mark_no_return(ranges, values["range_max"])
        header = msg.header
        meta.update({
            "source": str(self.path), "format": self.stats.format, "topic": topic, "index": number - 1,
            "frame_id": header.frame_id, "stamp": header.stamp.sec + 1e-9 * header.stamp.nanosec,
            "bag_time_ns": int(timestamp), "pose_source": "none", "no_return": no_return, "erroneous": 0,
            "variance_model": self.variance.to_dict(),
        })
        return Scan(
            ranges=ranges, variances=self.variance.variances(ranges), angle_min=angle_min,
            angle_increment=increment, range_min=values["range_min"], range_max=values["range_max"],
            intensities=intensities, time_increment=abs(values["time_increment"]),
            scan_time=values["scan_time"], meta=meta,
        )


def _time_range(placer: _Placer | None) -> str:
    if placer is None:
        return "no poses"
    return "; ".join(f"{child}: {edge[1].start:.9f} to {edge[1].end:.9f} s" for child, edge in placer.edges.items()
                     if isinstance(edge[1], PoseTrack)) or "none"


def read_rosbag(path, **options) -> ScanLog:
    """Read one LaserScan topic of a bag into memory; ``options`` as :class:`RosbagReader`."""
    reader = RosbagReader(path, **options)
    scans = list(reader)
    return ScanLog(scans=scans, stats=reader.stats)


def write_rosbag(path, scans: Iterable[Scan], *, topic: str = "/scan", version: int = 1,
                 frame_id: str = "laser", period: float = 0.1) -> int:
    """Write scans as ``sensor_msgs/LaserScan`` messages; return how many.

    ``version=1`` writes a ROS 1 bag (``path`` should end in ``.bag``), ``version=2`` a
    ROS 2 bag directory (sqlite3 storage).  The path must not exist.  Stamps come from
    ``meta["stamp"]`` (s) when present, else ``k · period``.  Poses and variances are
    not written (LaserScan has no field for them).
    """
    _, _, Stores, get_typestore = _rosbags()
    if version == 1:
        from rosbags.rosbag1 import Writer

        typestore = get_typestore(Stores.ROS1_NOETIC)
        writer = Writer(Path(path))
        serialize = typestore.serialize_ros1
    elif version == 2:
        from rosbags.rosbag2 import Writer

        typestore = get_typestore(Stores.ROS2_HUMBLE)
        writer = Writer(Path(path), version=9)
        serialize = typestore.serialize_cdr
    else:
        raise ValueError(f"version must be 1 or 2, got {version!r}")
    LaserScan = typestore.types[LASERSCAN]
    Header = typestore.types["std_msgs/msg/Header"]
    Time = typestore.types["builtin_interfaces/msg/Time"]
    has_seq = "seq" in Header.__dataclass_fields__
    count = 0
    with writer:
        connection = writer.add_connection(topic, LASERSCAN, typestore=typestore)
        for k, scan in enumerate(scans):
            stamp = float((scan.meta or {}).get("stamp", k * period))
            sec = int(math.floor(stamp))
            nanosec = min(int(round((stamp - sec) * 1e9)), 999_999_999)
            header = Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id, **({"seq": k} if has_seq else {}))
            n = len(scan)
            msg = LaserScan(
                header=header, angle_min=scan.angle_min, angle_max=scan.angle_min + (n - 1) * scan.angle_increment,
                angle_increment=scan.angle_increment, time_increment=scan.time_increment,
                scan_time=scan.scan_time, range_min=scan.range_min, range_max=scan.range_max,
                ranges=np.asarray(scan.ranges, dtype=np.float32),
                intensities=np.asarray(scan.intensities if scan.intensities is not None else [], dtype=np.float32),
            )
            writer.write(connection, sec * 1_000_000_000 + nanosec, serialize(msg, LASERSCAN))
            count += 1
    return count
