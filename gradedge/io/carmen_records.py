"""The records of a CARMEN log, one line each: tokens with located errors, laser layouts.

:func:`parse_laser` reads the FLASER/RLASER, RAWLASER1–4 and ROBOTLASER1–2 layouts,
:func:`parse_vertex` a VERTEX2 corrected pose; every field is checked and a bad one
raises a :class:`~gradedge.io.base.LogError` naming the file, line, record and field.
:mod:`gradedge.io.carmen` runs them over a file and pairs scans with poses.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gradedge.io.base import MAX_ANGLE_INCREMENT, LogError, shorten

__all__ = ["Line", "LaserRecord", "field_names", "guess_increment", "parse_laser", "parse_vertex", "compose",
           "relative"]

_ROBOT_TAIL = ("laser_x", "laser_y", "laser_theta", "robot_x", "robot_y", "robot_theta",
               "tv", "rv", "forward_safety_dist", "side_safety_dist", "turn_axis")
_STAMP_TAIL = ("ipc_timestamp", "hostname", "logger_timestamp")
_HEADER = ("laser_type", "start_angle", "field_of_view", "angular_resolution", "max_range",
           "accuracy", "remission_mode", "num_readings")
_FLASER_POSE = ("x", "y", "theta", "odom_x", "odom_y", "odom_theta")
_FLASER_TAIL = _FLASER_POSE + _STAMP_TAIL


def guess_increment(n: int) -> float:
    """CARMEN's ``carmen_laser_guess_angle_increment`` for FLASER records."""
    if n in (180, 181):
        return math.pi / 180.0
    if n in (360, 361):
        return math.pi / 360.0
    if n in (400, 401):
        return math.pi / 720.0
    return math.pi / (n - 1) if n > 1 else math.pi


class Line:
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


class LaserRecord:
    """A parsed laser record, before its pose is chosen."""

    __slots__ = ("lineno", "record", "ranges", "remissions", "start_angle", "increment",
                 "max_range", "laser_pose", "robot_pose", "meta")

    def __init__(self, **kw):
        for key, value in kw.items():
            setattr(self, key, value)


def field_names(*segments):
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


def parse_laser(line: Line, layout: str) -> LaserRecord:
    t = line.tokens
    meta: dict[str, Any] = {}
    if layout == "flaser":
        line.need(2, field_names("type", "num_readings"))
        n = line.int(1, "num_readings", minimum=1)
        line.need(2 + n + 9, field_names("type", "num_readings", ("range", n), *_FLASER_TAIL))
        line.exact(2 + n + 9, "num_readings", f"num_readings={n} and the FLASER layout")
        ranges = line.floats(2, n, "range")
        laser_pose = line.pose(2 + n, _FLASER_POSE[:3])
        robot_pose = line.pose(5 + n, _FLASER_POSE[3:])
        stamp = 8 + n
        start_angle, increment, max_range, remissions = -math.pi / 2.0, guess_increment(n), 80.0, None
        meta["config"] = "guessed (FLASER logs none)"
    else:
        head = ("type", *_HEADER)
        line.need(9, field_names(*head))
        meta["laser_type"] = line.int(1, "laser_type", minimum=-(2**31))
        start_angle = line.float(2, "start_angle")
        meta["field_of_view"] = line.float(3, "field_of_view")
        increment = line.float(4, "angular_resolution")
        max_range = line.float(5, "max_range")
        meta["accuracy"] = line.float(6, "accuracy", finite=False)
        meta["remission_mode"] = line.int(7, "remission_mode", minimum=-(2**31))
        n = line.int(8, "num_readings", minimum=1)
        line.need(10 + n, field_names(*head, ("range", n), "num_remissions"))
        m = line.int(9 + n, "num_remissions", hint=f" (does num_readings={n} match the readings?)")
        if m not in (0, n):
            raise line.error("num_remissions", f"must be 0 or num_readings={n}, got {m}")
        tail = (_ROBOT_TAIL if layout == "robotlaser" else ()) + _STAMP_TAIL
        total = 10 + n + m + len(tail)
        line.need(total, field_names(*head, ("range", n), "num_remissions", ("remission", m), *tail))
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
    return LaserRecord(lineno=line.lineno, record=line.record, ranges=ranges, remissions=remissions,
                   start_angle=start_angle, increment=increment, max_range=max_range,
                   laser_pose=laser_pose, robot_pose=robot_pose, meta=meta)


def parse_vertex(line: Line) -> tuple[int, tuple[float, float, float]]:
    line.need(5, field_names("type", "id", "x", "y", "theta"))
    line.exact(5, "theta", "'VERTEX2 id x y theta'")
    return line.int(1, "id", minimum=-(2**63)), line.pose(2, ("x", "y", "theta"))


def compose(a, b) -> tuple[float, float, float]:
    """Pose composition a ⊕ b (x, y, θ)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2])


def relative(a, b) -> tuple[float, float, float]:
    """a⁻¹ ⊕ b: pose b in the frame of pose a."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return (c * dx + s * dy, -s * dx + c * dy, math.remainder(b[2] - a[2], math.tau))
