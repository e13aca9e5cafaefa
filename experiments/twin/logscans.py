"""A posed 2-D laser log as arrays, and its two halves (even scans build, odd scans test).

Conventions: ranges in m, +inf where the sensor returned nothing (REP 117, as
:mod:`gradedge.io` reads it), -inf closer than ``range_min``; angles in rad; poses
``(x, y, heading)`` of the vehicle (m, m, rad), sensor origins ``(x, y)`` of the laser.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import gradedge as ge
import gradedge.io as gio

__all__ = ["LogScans", "read_log", "range_quantum"]


@dataclass(frozen=True, eq=False)
class LogScans:
    """The scans of one log, all with the same beams.

    Attributes
    ----------
    path : str
    ranges : (N, n) float
        Range of beam i of scan k (m); +inf no return, -inf too close.
    poses : (N, 3) float
        Vehicle poses (m, m, rad).
    origins : (N, 2) float
        Laser positions in the world plane (m).
    headings : (N,) float
        Laser headings (rad): beam i of scan k looks along ``headings[k] + bearings[i]``.
    index : (N,) int
        Each scan's index in the log.
    angle_min, angle_increment, range_min, range_max : float
        The scanner's beams (rad) and limits (m), as the log gives them.
    variance : gradedge.io.VarianceModel
        The range noise the detectors assume (the read options' σ).
    meta : dict
        The first scan's ``meta`` (format, record, field of view).
    """

    path: str
    ranges: np.ndarray
    poses: np.ndarray
    origins: np.ndarray
    headings: np.ndarray
    index: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    variance: object
    meta: dict

    def __len__(self) -> int:
        return int(self.ranges.shape[0])

    @property
    def n_beams(self) -> int:
        return int(self.ranges.shape[1])

    @property
    def bearings(self) -> np.ndarray:
        """(n,) float: each beam's bearing relative to the laser heading (rad)."""
        return self.angle_min + self.angle_increment * np.arange(self.n_beams, dtype=np.float64)

    def world_angles(self) -> np.ndarray:
        """(N, n) float: each beam's direction in the world plane (rad)."""
        return self.headings[:, None] + self.bearings[None, :]

    def points(self, ranges: np.ndarray | None = None) -> np.ndarray:
        """(N, n, 2) float: world points of ``ranges`` (default the measured ones); not finite where they are not."""
        r = self.ranges if ranges is None else ranges
        a = self.world_angles()
        with np.errstate(invalid="ignore"):
            return np.stack([self.origins[:, None, 0] + r * np.cos(a), self.origins[:, None, 1] + r * np.sin(a)],
                            axis=2)

    def subset(self, rows: np.ndarray) -> "LogScans":
        """The scans ``rows`` ((m,) int) only."""
        rows = np.asarray(rows, dtype=np.int64)
        return LogScans(self.path, self.ranges[rows], self.poses[rows], self.origins[rows], self.headings[rows],
                        self.index[rows], self.angle_min, self.angle_increment, self.range_min, self.range_max,
                        self.variance, self.meta)

    def halves(self) -> tuple["LogScans", "LogScans"]:
        """(even, odd): the scans of even and odd position in the log; the even ones build, the odd ones test."""
        k = np.arange(len(self))
        return self.subset(k[k % 2 == 0]), self.subset(k[k % 2 == 1])

    def scan(self, k: int, ranges: np.ndarray | None = None) -> ge.Scan:
        """Scan ``k`` as a :class:`gradedge.Scan` (or ``ranges`` in its place), variances from :attr:`variance`."""
        r = self.ranges[k] if ranges is None else np.asarray(ranges, dtype=np.float64)
        return ge.Scan(ranges=r, variances=self.variance.variances(r), angle_min=self.angle_min,
                       angle_increment=self.angle_increment, range_min=self.range_min, range_max=self.range_max,
                       pose=tuple(float(v) for v in self.poses[k]),
                       origin=(float(self.origins[k, 0]), float(self.origins[k, 1]), 0.0),
                       meta={"timestamp": float(k)})


def read_log(path, read=None, max_scans: int | None = None) -> LogScans:
    """Read every scan of a posed log (CARMEN or ROS bag, :func:`gradedge.io.open_scans`).

    ``read``: :class:`gradedge.experiments.sources.log_config.ReadOptions` (σ ``auto`` is
    resolved against the log).  Raises :class:`gradedge.io.LogError` naming the file when a
    scan has no pose, when the scans' beams differ, or when it holds fewer than 4 scans.
    """
    from gradedge.experiments.sources.log_config import ReadOptions

    read = ReadOptions() if read is None else read
    read, _ = read.resolve(path)
    reader = read.open(path)
    ranges, poses, origins, headings, index = [], [], [], [], []
    first = None
    for k, s in enumerate(reader):
        if s.pose is None:
            note = s.meta.get("pose_note")
            raise gio.LogError(path, None, (
                f"scan {s.meta.get('index', k)} has no pose; a twin needs a log whose every scan has a pose "
                f"(CARMEN: VERTEX2 corrected poses or logged ones; bags: nav_msgs/Odometry or /tf, --pose-topic)"
                + (f": {note}" if note else "")))
        if first is None:
            first = s
        elif (len(s) != len(first) or abs(s.angle_min - first.angle_min) > 1e-9
              or abs(s.angle_increment - first.angle_increment) > 1e-12):
            raise gio.LogError(path, None, f"scan {s.meta.get('index', k)} has {len(s)} beams from "
                                           f"{s.angle_min:g} rad by {s.angle_increment:g} rad, the first "
                                           f"{len(first)} from {first.angle_min:g} by {first.angle_increment:g}: "
                                           f"a twin needs one scanner's beams throughout")
        ranges.append(np.asarray(s.ranges, dtype=np.float64))
        poses.append(s.pose)
        origins.append(s.sensor_xy())
        headings.append(s.heading())
        index.append(int(s.meta.get("index", k)))
        if max_scans is not None and len(ranges) >= max_scans:
            break
    if len(ranges) < 4:
        raise gio.LogError(path, None, f"{len(ranges)} scan(s); a twin needs at least 4 posed scans (two halves)")
    meta = dict(first.meta)
    stats = getattr(reader, "stats", None)
    # what a lenient read passed over, said where the twin's numbers are (every later scan
    # moves between the halves when one is skipped)
    meta["skipped"] = int(getattr(stats, "skipped", 0))
    meta["skipped_lines"] = list(getattr(stats, "skipped_lines", []))
    return LogScans(str(path), np.array(ranges), np.array(poses, dtype=np.float64),
                    np.array(origins, dtype=np.float64), np.array(headings, dtype=np.float64),
                    np.array(index, dtype=np.int64), float(first.angle_min), float(first.angle_increment),
                    float(first.range_min), float(first.range_max), read.range_sigma, meta)


def range_quantum(ranges: np.ndarray) -> float:
    """The step the log's ranges are written in (m): 0.01 when every finite range is a
    whole number of cm, 0.001 of mm, else 0 (not quantised)."""
    r = ranges[np.isfinite(ranges)]
    for q in (0.01, 0.001):
        if r.size and np.all(np.abs(r / q - np.round(r / q)) < 1e-6):
            return q
    return 0.0
