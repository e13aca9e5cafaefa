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
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np

from gradedge.io.bag_access import LASERSCAN, NO_POSES, ODOMETRY, TFMESSAGE, bag_path, failure, is_rosbag, \
    bag_messages, open_bag, rosbags_api
from gradedge.io.bag_poses import Placer, choose_pose_topic, load_placer, pose_topics, time_range
from gradedge.io.base import MAX_ANGLE_INCREMENT, LogError, ReadStats, ScanLog, mark_no_return
from gradedge.io.variance import DEFAULT_VARIANCE, VarianceModel
from gradedge.scan import Scan

__all__ = ["RosbagReader", "read_rosbag", "write_rosbag", "laser_topics", "pose_topics", "is_rosbag", "LASERSCAN",
           "ODOMETRY", "TFMESSAGE", "NO_POSES"]

def _laser_topics(reader) -> dict[str, int]:
    return {name: info.msgcount for name, info in sorted(reader.topics.items()) if info.msgtype == LASERSCAN}


def laser_topics(path) -> dict[str, int]:
    """The bag's ``sensor_msgs/LaserScan`` topics and their message counts."""
    reader, _ = open_bag(bag_path(path))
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
        self.path = bag_path(path)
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
        reader, AnyReaderError = open_bag(self.path)
        try:
            topic = _choose_topic(self.path, reader, self.topic)
            stats.laser = topic
            pose_topic, pose_note = choose_pose_topic(self.path, reader, self.pose_topic)
            stats.pose_topic = pose_topic
            placer = None
            if pose_topic is not None:
                placer = load_placer(self.path, reader, pose_topic, stats, self.lenient, AnyReaderError)
                source = "odometry" if reader.topics[pose_topic].msgtype == ODOMETRY else "tf"
            connections = [c for c in reader.connections if c.topic == topic]
            messages = bag_messages(self.path, reader, connections, stats, self.lenient, topic, lambda: stats.lines)
            for number, (connection, timestamp, raw) in enumerate(messages, 1):
                stats.lines += 1
                try:
                    try:
                        msg = reader.deserialize(raw, connection.msgtype)
                    except Exception as exc:  # noqa: BLE001 - see failure
                        raise LogError(self.path, number, f"cannot deserialise: {failure(exc)}",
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
                    f"{pose_topic} ({time_range(placer)}); {stats.skipped} bad messages skipped"), record=topic)
            raise LogError(self.path, None, f"no scans on topic {topic!r} ({stats.skipped} bad messages skipped)",
                           record=topic)

    def _place(self, scan: Scan, placer: Placer, source: str, pose_topic: str, number: int) -> Scan | None:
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
    _, _, Stores, get_typestore = rosbags_api()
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
