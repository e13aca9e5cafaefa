"""CARMEN log files: laser records in, :class:`gradedge.Scan` out (and back).

A CARMEN log holds one record per line, fields separated by spaces, the record type
first.  The laser records read (CARMEN ``readlog.c`` field order):

``FLASER`` / ``RLASER`` (old front / rear laser)
    ``n r_1 … r_n x y theta odom_x odom_y odom_theta ipc_timestamp hostname logger_timestamp``
    — no configuration is logged; as CARMEN does, the start angle is −π/2 and the
    increment is guessed from n (180/181 → 1°, 360/361 → 0.5°, 400/401 → 0.25°,
    else π/(n−1)), max range 80 m.  ``x y theta`` is the laser's pose, ``odom_*`` the
    robot's.
``RAWLASER1`` … ``RAWLASER4``
    ``laser_type start_angle field_of_view angular_resolution max_range accuracy
    remission_mode n r_1 … r_n m rem_1 … rem_m ipc_timestamp hostname logger_timestamp``
    — no pose.
``ROBOTLASER1`` / ``ROBOTLASER2``
    as ``RAWLASER`` up to the remissions, then ``laser_x laser_y laser_theta robot_x
    robot_y robot_theta tv rv forward_safety_dist side_safety_dist turn_axis
    ipc_timestamp hostname logger_timestamp``.
``VERTEX2 id x y theta``
    a corrected (SLAM-optimised) robot pose.  **The k-th VERTEX2 line belongs to the
    k-th laser record** (counting lines, also bad ones skipped in lenient mode), not
    to the scan whose index equals ``id``; ``id`` is kept in ``meta["vertex_id"]``.

Angles are in radians, ranges and positions in metres.

Poses
-----
``Scan.pose`` is the robot's pose ``(x, y, heading)``: the VERTEX2 pose when the log
has them, else the robot pose logged in the laser record (``odom_*`` for FLASER,
``robot_*`` for ROBOTLASER), else ``None`` (RAWLASER).  When the record logs the
laser's pose too, the laser's offset from the robot (``robot⁻¹ ⊕ laser``) gives
``Scan.origin`` (z = 0) from the chosen robot pose, and its rotation is added to the
start angle so that bearings stay relative to the robot's heading.
``meta["pose_source"]`` says which pose was used (``VERTEX2``, ``logged``, ``none``).

``poses="auto"`` (default) uses VERTEX2 poses when one comes before the first laser
record, the logged ones otherwise (and then a later VERTEX2 is an error: pass
``poses="corrected"``, which holds scans back until their VERTEX2 arrives, to pair
VERTEX2 records written after the scans).  ``poses="logged"`` ignores VERTEX2.

Readings
--------
Readings at or above the record's ``max_range`` field (fr079: field 50.0, no-return
code 81.91) mean "no return" and become ``+inf`` (REP 117); finite readings ≤ 0 (no
physical range; CARMEN logs no minimum range) become ``NaN`` ("erroneous").  Both
are counted per scan (``meta["no_return"]``, ``meta["erroneous"]``) and in the
reader's :class:`~gradedge.io.ReadStats`.  ``range_min`` is 0.  Variances come from a
:class:`~gradedge.io.VarianceModel` (CARMEN records none), stated in
``meta["variance_model"]``.  Remissions, when one per reading, become ``intensities``.

Other records
-------------
Known, ignored (counted in ``stats.ignored``): lines starting with ``#``, blank
lines (not counted), :data:`IGNORED_RECORDS` (CARMEN's other messages — ``PARAM``,
``SYNC``, ``ODOM``, ``TRUEPOS``, GPS, sonar, ... — and graph records such as
``EDGE2``), and laser records of another type than the one read (a log with front
and rear lasers gives the first type seen unless ``laser=`` says otherwise).
Anything else is an unknown record: an error, or a skipped line when ``lenient``.

Bad input
---------
A truncated line, a reading count that does not match the line, a field that is not
a number (or not an integer where one is needed), an impossible value (increment 0,
non-finite pose, ...) or an unknown record type raises :class:`~gradedge.io.LogError`
naming the file, the line number and the field.  A laser record whose angle increment is π/6 or more in
magnitude (:data:`~gradedge.io.MAX_ANGLE_INCREMENT`: no detector takes it; for
FLASER, CARMEN's guess from too few readings) and one whose pose makes no finite
origin are that line's fault too.  With ``lenient=True`` such lines are skipped and
counted (``stats.skipped``, ``stats.skipped_lines``, each message cut to
:data:`~gradedge.io.MAX_SKIPPED_CHARS` characters).  An empty file or one without
laser scans is an error either way.  A UTF-8 byte order mark before the first record
is dropped.  A ``.gz`` log that is cut short or corrupt ends with a LogError at the
line it breaks off in; with ``lenient=True`` the scans before are kept,
``stats.truncated`` is set and the error is the last skipped line.

What fr079 contains (../shared/data/fr079/fr079.log)
---------------------------------------------------
1464 ``ROBOTLASER1`` records (laser type 0, start angle −π/2, 360 readings every
0.008727 rad, max_range field 50.0, no remissions), each right after its
``VERTEX2`` (ids 0…1463 in order), then 2307 ``EDGE2`` records under ``#SEQUENTIAL``
and ``#LOOP`` markers.  Its robot pose fields equal the VERTEX2 poses; its laser pose
fields are the robot pose moved 0.04 m backwards (the laser's mounting offset).
10528 readings (2 %) are the no-return code 81.91.
"""

from __future__ import annotations

import gzip
import math
import os
import zlib
from collections import deque
from contextlib import contextmanager, nullcontext
from typing import IO, Any, Iterable, Iterator

import numpy as np

from gradedge.io.base import MAX_ANGLE_INCREMENT, MAX_LINE_CHARS, LogError, ReadStats, ScanLog, mark_no_return, \
    regular_file, shorten
from gradedge.io.variance import DEFAULT_VARIANCE, VarianceModel
from gradedge.scan import Scan

__all__ = [
    "CarmenReader", "read_carmen", "write_carmen",
    "LASER_RECORDS", "IGNORED_RECORDS", "POSE_MODES",
]

#: Laser record types read, by layout.
LASER_RECORDS: dict[str, str] = {
    "FLASER": "flaser", "RLASER": "flaser",
    "RAWLASER1": "rawlaser", "RAWLASER2": "rawlaser", "RAWLASER3": "rawlaser", "RAWLASER4": "rawlaser",
    "ROBOTLASER1": "robotlaser", "ROBOTLASER2": "robotlaser",
}

#: Legitimate CARMEN (and TORO/g2o graph) record types that carry no laser scan:
#: skipped and counted in ``ReadStats.ignored``.
IGNORED_RECORDS = frozenset({
    "PARAM", "SYNC", "ODOM", "TRUEPOS", "ROBOTVELOCITY", "VECTORMOVE", "BASEVELOCITY",
    "FOLLOWTRAJECTORY", "SONAR", "BUMPER", "SCANMARK", "POSITIONLASER", "IMU",
    "GPSNMEA", "NMEAGGA", "NMEARMC", "LASER3", "LASER4", "REARLASER",
    "EDGE2", "EDGE3", "VERTEX3", "EDGE", "VERTEX", "VERTEX_SE2", "EDGE_SE2", "FIX",
})

#: Accepted values of the ``poses`` argument.
POSE_MODES = ("auto", "corrected", "logged")

_ROBOT_TAIL = ("laser_x", "laser_y", "laser_theta", "robot_x", "robot_y", "robot_theta",
               "tv", "rv", "forward_safety_dist", "side_safety_dist", "turn_axis")
_STAMP_TAIL = ("ipc_timestamp", "hostname", "logger_timestamp")
_HEADER = ("laser_type", "start_angle", "field_of_view", "angular_resolution", "max_range",
           "accuracy", "remission_mode", "num_readings")
_FLASER_POSE = ("x", "y", "theta", "odom_x", "odom_y", "odom_theta")
_FLASER_TAIL = _FLASER_POSE + _STAMP_TAIL


def _guess_increment(n: int) -> float:
    """CARMEN's ``carmen_laser_guess_angle_increment`` for FLASER records."""
    if n in (180, 181):
        return math.pi / 180.0
    if n in (360, 361):
        return math.pi / 360.0
    if n in (400, 401):
        return math.pi / 720.0
    return math.pi / (n - 1) if n > 1 else math.pi


class _Line:
    """The tokens of one line, with field access that raises a located LogError."""

    __slots__ = ("path", "lineno", "record", "tokens")

    def __init__(self, path: str, lineno: int, tokens: list[str]):
        self.path, self.lineno, self.record, self.tokens = path, lineno, tokens[0], tokens

    def error(self, field: str | None, reason: str) -> LogError:
        return LogError(self.path, self.lineno, reason, record=self.record, field=field)

    def need(self, count: int, names) -> None:
        """At least ``count`` tokens; else name the first missing field, ``names(i)``."""
        have = len(self.tokens)
        if have < count:
            raise self.error(names(have), f"missing: the line ends after {have} fields, "
                                          f"the record needs at least {count} (truncated?)")

    def exact(self, count: int, field: str, hint: str) -> None:
        have = len(self.tokens)
        if have != count:
            raise self.error(field, f"the line has {have} fields, but {hint} make {count}")

    def float(self, i: int, name: str, *, finite: bool = True) -> float:
        try:
            value = float(self.tokens[i])
        except ValueError:
            raise self.error(name, f"not a number: {shorten(self.tokens[i], 40)!r}") from None
        if finite and not math.isfinite(value):
            raise self.error(name, f"must be finite, got {shorten(self.tokens[i], 40)!r}")
        return value

    def int(self, i: int, name: str, *, minimum: int = 0, hint: str = "") -> int:
        token = self.tokens[i]
        try:
            value = int(token)
        except ValueError:
            raise self.error(name, f"not an integer: {shorten(token, 40)!r}{hint}") from None
        if value < minimum:
            raise self.error(name, f"must be >= {minimum}, got {value}")
        return value

    def floats(self, start: int, n: int, name: str) -> np.ndarray:
        chunk = self.tokens[start:start + n]
        try:
            return np.array(chunk, dtype=np.float64)
        except ValueError:
            for j, token in enumerate(chunk):
                try:
                    float(token)
                except ValueError:
                    raise self.error(f"{name}[{j}]", f"not a number: {shorten(token, 40)!r}") from None
            raise  # pragma: no cover - numpy refused what float() accepts

    def pose(self, start: int, names: tuple[str, str, str]) -> tuple[float, float, float]:
        return (self.float(start, names[0]), self.float(start + 1, names[1]), self.float(start + 2, names[2]))


class _Record:
    """A parsed laser record, before its pose is chosen."""

    __slots__ = ("lineno", "record", "ranges", "remissions", "start_angle", "increment",
                 "max_range", "laser_pose", "robot_pose", "meta")

    def __init__(self, **kw):
        for key, value in kw.items():
            setattr(self, key, value)


def _field_names(*segments):
    """``name(i)``: the name of field ``i`` of a layout of single fields (str) and
    ``(prefix, count)`` runs, e.g. ``("range", 360)`` for ``range[0]`` … ``range[359]``."""

    def name(i: int) -> str:
        j = i
        for segment in segments:
            if isinstance(segment, str):
                if j == 0:
                    return segment
                j -= 1
            else:
                prefix, count = segment
                if j < count:
                    return f"{prefix}[{j}]"
                j -= count
        return f"field {i}"

    return name


def _parse_laser(line: _Line, layout: str) -> _Record:
    t = line.tokens
    meta: dict[str, Any] = {}
    if layout == "flaser":
        line.need(2, _field_names("type", "num_readings"))
        n = line.int(1, "num_readings", minimum=1)
        line.need(2 + n + 9, _field_names("type", "num_readings", ("range", n), *_FLASER_TAIL))
        line.exact(2 + n + 9, "num_readings", f"num_readings={n} and the FLASER layout")
        ranges = line.floats(2, n, "range")
        laser_pose = line.pose(2 + n, _FLASER_POSE[:3])
        robot_pose = line.pose(5 + n, _FLASER_POSE[3:])
        stamp = 8 + n
        start_angle, increment, max_range, remissions = -math.pi / 2.0, _guess_increment(n), 80.0, None
        meta["config"] = "guessed (FLASER logs none)"
    else:
        head = ("type", *_HEADER)
        line.need(9, _field_names(*head))
        meta["laser_type"] = line.int(1, "laser_type", minimum=-(2**31))
        start_angle = line.float(2, "start_angle")
        meta["field_of_view"] = line.float(3, "field_of_view")
        increment = line.float(4, "angular_resolution")
        max_range = line.float(5, "max_range")
        meta["accuracy"] = line.float(6, "accuracy", finite=False)
        meta["remission_mode"] = line.int(7, "remission_mode", minimum=-(2**31))
        n = line.int(8, "num_readings", minimum=1)
        line.need(10 + n, _field_names(*head, ("range", n), "num_remissions"))
        m = line.int(9 + n, "num_remissions", hint=f" (does num_readings={n} match the readings?)")
        if m not in (0, n):
            raise line.error("num_remissions", f"must be 0 or num_readings={n}, got {m}")
        tail = (_ROBOT_TAIL if layout == "robotlaser" else ()) + _STAMP_TAIL
        total = 10 + n + m + len(tail)
        line.need(total, _field_names(*head, ("range", n), "num_remissions", ("remission", m), *tail))
        line.exact(total, "num_readings", f"num_readings={n} and num_remissions={m}")
        ranges = line.floats(9, n, "range")
        remissions = line.floats(10 + n, m, "remission") if m else None
        base = 10 + n + m
        laser_pose = robot_pose = None
        if layout == "robotlaser":
            laser_pose = line.pose(base, _ROBOT_TAIL[0:3])
            robot_pose = line.pose(base + 3, _ROBOT_TAIL[3:6])
            base += len(_ROBOT_TAIL)
        stamp = base
        if increment == 0.0:
            raise line.error("angular_resolution", "must not be 0")
        if not max_range > 0.0:
            raise line.error("max_range", f"must be > 0, got {shorten(t[5], 40)!r}")
    if not abs(increment) < MAX_ANGLE_INCREMENT:
        field = "num_readings" if layout == "flaser" else "angular_resolution"
        how = f"CARMEN's guess for {n} readings is" if layout == "flaser" else "got"
        raise line.error(field, f"the angle increment must be below π/6 = {MAX_ANGLE_INCREMENT:.6f} rad in magnitude "
                                f"(the detectors' geometry, Eq. 1), {how} {increment!r}")
    meta["timestamp"] = line.float(stamp, "ipc_timestamp", finite=False)
    meta["hostname"] = t[stamp + 1]
    meta["logger_timestamp"] = line.float(stamp + 2, "logger_timestamp", finite=False)
    return _Record(lineno=line.lineno, record=line.record, ranges=ranges, remissions=remissions,
                   start_angle=start_angle, increment=increment, max_range=max_range,
                   laser_pose=laser_pose, robot_pose=robot_pose, meta=meta)


def _parse_vertex(line: _Line) -> tuple[int, tuple[float, float, float]]:
    line.need(5, _field_names("type", "id", "x", "y", "theta"))
    line.exact(5, "theta", "'VERTEX2 id x y theta'")
    return line.int(1, "id", minimum=-(2**63)), line.pose(2, ("x", "y", "theta"))


def _compose(a, b) -> tuple[float, float, float]:
    """Pose composition a ⊕ b (x, y, θ)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2])


def _relative(a, b) -> tuple[float, float, float]:
    """a⁻¹ ⊕ b: pose b in the frame of pose a."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return (c * dx + s * dy, -s * dx + c * dy, math.remainder(b[2] - a[2], math.tau))


class CarmenReader:
    """Stream the scans of a CARMEN log, one :class:`~gradedge.Scan` at a time.

    Parameters
    ----------
    source : path or iterable of str
        A file path (``.gz`` is decompressed) or an open text file / any iterable of
        lines.  Lines are read lazily: iterating yields each scan as soon as its line
        (and, for corrected poses, its VERTEX2) has been read.
    variance : VarianceModel, optional
        Range variance model (default :data:`~gradedge.io.DEFAULT_VARIANCE`, σ = 1 cm).
    lenient : bool
        Skip bad lines (counted in :attr:`stats`) instead of raising :class:`LogError`.
    poses : {"auto", "corrected", "logged"}
        Where ``Scan.pose`` comes from (see the module docstring).
    laser : str, optional
        Laser record type to read (e.g. ``"ROBOTLASER1"``); default the first seen.
    range_max : float, optional
        Override the record's max range (m): readings at or above it become ``+inf``.

    Attributes
    ----------
    stats : ReadStats
        Filled while iterating; complete when the iteration ends.  Each iteration over
        a path starts afresh; a file object can be iterated once.
    """

    def __init__(self, source, *, variance: VarianceModel | None = None, lenient: bool = False,
                 poses: str = "auto", laser: str | None = None, range_max: float | None = None):
        if poses not in POSE_MODES:
            raise ValueError(f"poses must be one of {', '.join(POSE_MODES)}, got {poses!r}")
        if laser is not None and laser not in LASER_RECORDS:
            raise ValueError(f"laser must be one of {', '.join(LASER_RECORDS)}, got {laser!r}")
        if range_max is not None and not (float(range_max) > 0.0):
            raise ValueError(f"range_max must be > 0, got {range_max!r}")
        if variance is None:
            variance = DEFAULT_VARIANCE
        if not isinstance(variance, VarianceModel):
            raise TypeError(f"variance must be a VarianceModel, got {type(variance).__name__}")
        self.source = source
        self.path = os.fspath(source) if isinstance(source, (str, os.PathLike)) else getattr(source, "name", "<stream>")
        self.path = str(self.path)
        self.variance = variance
        self.lenient = bool(lenient)
        self.poses = poses
        self.laser = laser
        self.range_max = None if range_max is None else float(range_max)
        self.stats = self._fresh_stats()

    def _fresh_stats(self) -> ReadStats:
        return ReadStats(source=self.path, format="carmen", laser=self.laser,
                         variance_model=self.variance.to_dict())

    @contextmanager
    def _lines(self) -> Iterator[Iterable[str]]:
        if isinstance(self.source, (str, os.PathLike)):
            why = regular_file(self.path)
            if why is not None:
                raise LogError(self.path, None, f"cannot read as a log: {why}")
            try:
                # utf-8-sig: a byte order mark before the first record is not part of its type
                if self.path.endswith(".gz"):
                    handle: IO[str] = gzip.open(self.path, "rt", encoding="utf-8-sig", errors="replace")
                else:
                    handle = open(self.path, encoding="utf-8-sig", errors="replace")
            except OSError as exc:
                raise LogError(self.path, None, f"cannot open: {exc.strerror or exc}") from None
            with handle:
                yield self._guarded(handle)
        else:
            with nullcontext(self.source) as lines:
                yield self._guarded(lines)

    def _guarded(self, handle) -> Iterator[str]:
        """The lines of ``handle``; a read that fails part-way (a ``.gz`` cut short or
        corrupt, an I/O error) ends them and leaves the reason in ``self._broken``."""
        try:
            if not hasattr(handle, "readline"):  # lines given as an iterable of str
                yield from handle
                return
            k = 0
            while True:
                # a bounded read: a file with no newline must not be read whole into one line
                line = handle.readline(MAX_LINE_CHARS + 1)
                if not line:
                    return
                k += 1
                if len(line) > MAX_LINE_CHARS and not line.endswith("\n"):
                    raise LogError(self.path, k, f"line longer than {MAX_LINE_CHARS:,} characters: not a CARMEN "
                                   "log (a binary file, or a file with no line breaks)")
                yield line
        except (EOFError, OSError, zlib.error) as exc:
            what = "truncated or corrupt compressed file" if self.path.endswith(".gz") else "read error"
            self._broken = f"{what}: {type(exc).__name__}: {exc}"

    def __iter__(self) -> Iterator[Scan]:
        self._broken = None
        self.stats = self._fresh_stats()
        with self._lines() as lines:
            yield from self._scans(lines)

    # -- the loop ---------------------------------------------------------------------

    def _scans(self, lines: Iterable[str]) -> Iterator[Scan]:
        stats, lenient, path = self.stats, self.lenient, self.path
        laser = self.laser
        decided = None if self.poses == "auto" else self.poses
        n_laser = n_vertex = 0
        vertices: dict[int, tuple[int, tuple[float, float, float]]] = {}
        pending: deque[tuple[int, _Record]] = deque()
        any_content = False

        def fail(error: LogError) -> None:
            if not lenient:
                raise error
            stats.skip(error)

        def make(record: _Record, k: int, vertex) -> Scan | None:
            try:
                return self._scan(record, k, vertex)
            except ValueError as exc:  # what Scan refuses (an origin overflowing to inf, ...)
                fail(exc if isinstance(exc, LogError) else
                     LogError(path, record.lineno, str(exc), record=record.record))
                return None

        lineno = 0
        for lineno, text in enumerate(lines, 1):
            stats.lines += 1
            if lineno == 1 and text.startswith("\ufeff"):  # a BOM read through a file object
                text = text[1:]
            tokens = text.split()
            if not tokens:
                continue
            any_content = True
            name = tokens[0]
            if name.startswith("#"):
                stats.ignore("#")
                continue
            layout = LASER_RECORDS.get(name)
            if layout is not None:
                if laser is None:
                    laser = stats.laser = name
                if name != laser:
                    stats.ignore(name)
                    continue
                k, n_laser = n_laser, n_laser + 1
                if decided is None:
                    decided = "corrected" if n_vertex else "logged"
                try:
                    record = _parse_laser(_Line(path, lineno, tokens), layout)
                except LogError as error:
                    fail(error)
                    vertices.pop(k, None)
                    continue
                if decided == "logged":
                    scan = make(record, k, None)
                elif k < n_vertex and not pending:
                    scan = make(record, k, vertices.pop(k, None))
                else:
                    scan = None
                    pending.append((k, record))
                if scan is not None:
                    yield scan
            elif name == "VERTEX2":
                if decided == "logged":
                    if self.poses == "logged":
                        stats.ignore(name)
                    else:
                        fail(LogError(path, lineno, (
                            f"a VERTEX2 after {n_laser} {laser} records that had none: pass poses='corrected' "
                            "to pair VERTEX2 records written after their scans, or poses='logged' to ignore them"
                        ), record=name))
                    continue
                j, n_vertex = n_vertex, n_vertex + 1
                try:
                    vertices[j] = _parse_vertex(_Line(path, lineno, tokens))
                except LogError as error:
                    fail(error)
                while pending and pending[0][0] < n_vertex:
                    k, record = pending.popleft()
                    scan = make(record, k, vertices.pop(k, None))
                    if scan is not None:
                        yield scan
            elif name in IGNORED_RECORDS:
                stats.ignore(name)
            else:
                fail(LogError(path, lineno, (
                    "unknown record type; laser records read: " + ", ".join(LASER_RECORDS)
                    + "; other CARMEN records are ignored (gradedge.io.IGNORED_RECORDS)"
                ), record=name, field="type"))

        if self._broken is not None:
            # the line reached is the one the file breaks off in
            stats.truncated = True
            fail(LogError(path, lineno + 1, f"{self._broken}; the file ends here, after {lineno} complete lines"
                                            + (" (the scans before are kept: lenient)" if lenient else "")))
        if pending:
            fail(LogError(path, None, (
                f"{len(pending)} of {n_laser} {laser} records have no VERTEX2 ({n_vertex} VERTEX2 records; "
                "the k-th VERTEX2 belongs to the k-th scan)"
            ), record="VERTEX2"))
            while pending:
                k, record = pending.popleft()
                scan = make(record, k, None)
                if scan is not None:
                    yield scan
        if decided == "corrected" and n_vertex > n_laser:
            fail(LogError(path, None, (
                f"{n_vertex} VERTEX2 records for {n_laser} {laser} records (the k-th VERTEX2 belongs to the k-th scan)"
            ), record="VERTEX2"))
        if stats.scans == 0:
            if not any_content:
                raise LogError(path, None, "empty log: no records")
            found = ", ".join(f"{key} ×{value}" for key, value in sorted(stats.ignored.items())) or "none readable"
            raise LogError(path, None, f"no laser scans in the log (records found: {found}; "
                                       f"{stats.skipped} bad lines skipped)")

    def _scan(self, record: _Record, index: int, vertex) -> Scan:
        ranges = record.ranges
        increment, start_angle = record.increment, record.start_angle
        intensities = record.remissions
        meta = dict(record.meta)
        if increment < 0.0:  # sweep clockwise: store it counter-clockwise
            start_angle += increment * (ranges.shape[0] - 1)
            increment = -increment
            ranges = ranges[::-1].copy()
            intensities = None if intensities is None else intensities[::-1].copy()
            meta["reversed"] = True
        with np.errstate(invalid="ignore"):
            bad = np.isfinite(ranges) & (ranges <= 0.0)
        erroneous = int(np.count_nonzero(bad))
        if erroneous:
            ranges[bad] = np.nan
        range_max = record.max_range if self.range_max is None else self.range_max
        no_return = mark_no_return(ranges, range_max)

        pose = origin = None
        pose_source = "none"
        robot, laser = record.robot_pose, record.laser_pose
        if vertex is not None:
            meta["vertex_id"] = vertex[0]
            pose, pose_source = vertex[1], "VERTEX2"
        elif robot is not None:
            pose, pose_source = robot, "logged"
        if robot is not None:
            meta["logged_pose"] = robot
        if laser is not None:
            meta["laser_pose"] = laser
            if robot is not None and pose is not None:
                offset = _relative(robot, laser)
                x, y, _ = _compose(pose, offset)
                origin = (x, y, 0.0)
                start_angle += offset[2]
        meta.update({
            "source": self.path, "format": "carmen", "record": record.record, "line": record.lineno,
            "index": index, "pose_source": pose_source, "no_return": no_return, "erroneous": erroneous,
            "max_range_field": record.max_range, "variance_model": self.variance.to_dict(),
        })
        scan = Scan(
            ranges=ranges, variances=self.variance.variances(ranges), angle_min=start_angle,
            angle_increment=increment, range_min=0.0, range_max=range_max, intensities=intensities,
            pose=pose, origin=origin, meta=meta,
        )
        self.stats.count_scan(scan, pose_source)
        return scan


def read_carmen(source, **options) -> ScanLog:
    """Read a whole CARMEN log into memory: ``ScanLog(scans, stats)``.

    ``options`` are those of :class:`CarmenReader`.  For long logs prefer iterating a
    :class:`CarmenReader`, which holds one scan at a time.
    """
    reader = CarmenReader(source, **options)
    scans = list(reader)
    return ScanLog(scans=scans, stats=reader.stats)


def _number(value: float) -> str:
    return repr(float(value))


def write_carmen(dest, scans: Iterable[Scan], *, record: str = "ROBOTLASER1", vertices: bool = True,
                 no_return_code: float | None = None, hostname: str = "gradedge") -> int:
    """Write scans as a CARMEN log; return the number of scans written.

    Parameters
    ----------
    dest : path or text file
        Where to write (a path is created or overwritten).
    scans : iterable of Scan
    record : str
        ``ROBOTLASER1``/``ROBOTLASER2`` (config, robot and laser pose),
        ``RAWLASER1``…``4`` (config, no pose) or ``FLASER``/``RLASER`` (poses, no config:
        only scans whose angles match CARMEN's guesses read back the same).
    vertices : bool
        Write ``VERTEX2 k x y theta`` before the k-th scan when it has a pose, so that
        :class:`CarmenReader` reads the same poses back as corrected poses.
    no_return_code : float, optional
        Value written for ``+inf`` readings; default each scan's ``range_max`` (must be
        finite then).  ``-inf`` and ``NaN`` are written as ``-inf`` and ``nan``.
    hostname : str
        Written where CARMEN puts the logging host.

    Notes
    -----
    Variances are not written (CARMEN has no field for them): a reader recomputes
    them from its variance model.  The laser pose is ``origin`` (x, y; z is dropped)
    with the robot's heading plus ``angle_min`` minus the written start angle (the
    same, so 0 offset); a scan without ``origin`` gets the robot pose there.  A scan
    without ``pose`` written as ROBOTLASER/FLASER gets the pose (0, 0, 0): use
    RAWLASER for pose-less scans.  Timestamps come from ``meta["timestamp"]`` (default
    the scan index).
    """
    layout = LASER_RECORDS.get(record)
    if layout is None:
        raise ValueError(f"record must be one of {', '.join(LASER_RECORDS)}, got {record!r}")
    if any(ch.isspace() for ch in hostname) or not hostname:
        raise ValueError(f"hostname must be one word, got {hostname!r}")
    target = dest if hasattr(dest, "write") else None
    count = 0
    with (nullcontext(target) if target is not None else open(os.fspath(dest), "w", encoding="utf-8")) as out:
        for k, scan in enumerate(scans):
            if not isinstance(scan, Scan):
                raise TypeError(f"scans[{k}] is a {type(scan).__name__}, not a Scan")
            n = len(scan)
            if n == 0:
                raise ValueError(f"scans[{k}] has no readings")
            range_max = float(scan.range_max)
            code = range_max if no_return_code is None else float(no_return_code)
            ranges = np.array(scan.ranges, dtype=np.float64)
            if np.isposinf(ranges).any():
                if not (math.isfinite(code) and code >= range_max):
                    raise ValueError(f"scans[{k}]: +inf readings need a finite no_return_code >= range_max "
                                     f"({range_max}), got {code}")
                ranges[np.isposinf(ranges)] = code
            if layout != "flaser" and not math.isfinite(range_max):
                raise ValueError(f"scans[{k}]: CARMEN records need a finite range_max, got {range_max}")
            pose = scan.pose if scan.pose is not None else (0.0, 0.0, 0.0)
            laser = (scan.origin[0], scan.origin[1], pose[2]) if scan.origin is not None else pose
            meta = scan.meta or {}
            stamp = float(meta.get("timestamp", k))
            tail_stamp = f"{_number(stamp)} {hostname} {_number(float(meta.get('logger_timestamp', stamp)))}"
            readings = " ".join(map(_number, ranges.tolist()))
            if vertices and scan.pose is not None:
                out.write(f"VERTEX2 {k} {' '.join(map(_number, scan.pose))}\n")
            if layout == "flaser":
                fields = [record, str(n), readings, *map(_number, laser), *map(_number, pose), tail_stamp]
            else:
                header = [
                    record, str(int(meta.get("laser_type", 0))), _number(scan.angle_min),
                    _number(scan.angle_increment * n), _number(scan.angle_increment), _number(range_max),
                    _number(float(meta.get("accuracy", 0.01))), str(int(meta.get("remission_mode", 0))),
                    str(n), readings,
                ]
                if scan.intensities is not None:
                    header += [str(n), " ".join(map(_number, scan.intensities.tolist()))]
                else:
                    header += ["0"]
                if layout == "robotlaser":
                    header += [*map(_number, laser), *map(_number, pose), *(["0.0"] * 5)]
                fields = [*header, tail_stamp]
            out.write(" ".join(fields) + "\n")
            count += 1
    return count
