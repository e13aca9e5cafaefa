"""One sweep of a scanning range sensor, in the spirit of ``sensor_msgs/LaserScan``.

Conventions
-----------
* Bearings are counter-clockwise about +z, zero along the vehicle's heading:
  sample ``i`` is at ``angle_min + i * angle_increment`` (rad).
* Ranges follow REP 117: ``+inf`` no return within range, ``-inf`` too close,
  ``NaN`` erroneous.  A sample is *valid* when it is finite, inside
  ``[range_min, range_max]`` and its variance is finite and positive.
* ``variances`` is the range variance σ_r² of each sample (m²), the quantity the
  detector's Eq. 10 needs.
* ``pose`` is the vehicle pose ``(x, y, heading)`` in the world (m, m, rad);
  ``origin`` the sensor's position ``(x, y, z)`` in the world (m).
* The scan plane may be tilted by an elevation angle α (rad); world points are the
  horizontal projection ``r cos α`` of each range.

Optional truth arrays (filled by a simulator, ``None`` for real data):
``true_range`` (n,) float, ``object_id`` (n,) int (-1 where no object),
``hit_normal`` (n, 3) float, ``incidence`` (n,) float (rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gradedge.arrays import check_real, is_real, read_only, real_array

__all__ = ["Scan"]


def _vector(name: str, value: Any, n: int | None, dtype=np.float64) -> np.ndarray:
    """``value`` as a read-only 1-D array: a view of it when it is one already (the
    caller's array stays writable), else a new array."""
    arr = real_array(name, value, dtype)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} must have {n} samples like ranges, got {arr.shape[0]}")
    return read_only(arr)


@dataclass(frozen=True, eq=False)
class Scan:
    """A single sweep: ranges with per-sample variances and optional truth.

    The arrays are read-only views (the arrays given stay writable): a scan is shared by
    every detector, chance draw and truth computed from it, and none may change it for
    the others.  ``dataclasses.replace(scan, ranges=...)`` makes a changed copy.

    Attributes
    ----------
    ranges : (n,) float
        Measured ranges (m), REP 117 invalid values allowed.
    variances : (n,) float
        Range variance of each sample (m²); ``NaN`` or ``<= 0`` marks it invalid.
    angle_min : float
        Bearing of sample 0 relative to the vehicle heading (rad).
    angle_increment : float
        Angle between consecutive samples γ (rad), > 0.
    range_min, range_max : float
        Sensor limits (m).
    intensities : (n,) float or None
        Received amplitude, arbitrary units.
    pose : (3,) float or None
        Vehicle pose ``(x, y, heading)`` in the world.
    origin : (3,) float or None
        Sensor position ``(x, y, z)`` in the world.
    elevation : float
        Elevation angle α of the scan plane (rad), in (−π/2, π/2).
    meta : dict
        Free-form provenance (noise model, source file, ...).
    """

    ranges: np.ndarray
    variances: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float = 0.0
    range_max: float = math.inf
    intensities: np.ndarray | None = None
    pose: tuple[float, float, float] | None = None
    origin: tuple[float, float, float] | None = None
    elevation: float = 0.0
    time_increment: float = 0.0
    scan_time: float = 0.0
    true_range: np.ndarray | None = None
    object_id: np.ndarray | None = None
    hit_normal: np.ndarray | None = None
    incidence: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        ranges = _vector("ranges", self.ranges, None)
        n = ranges.shape[0]
        object.__setattr__(self, "ranges", ranges)
        object.__setattr__(self, "variances", _vector("variances", self.variances, n))
        for name in ("intensities", "true_range", "incidence"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _vector(name, value, n))
        if self.object_id is not None:
            object.__setattr__(self, "object_id", _vector("object_id", self.object_id, n, np.int64))
        if self.hit_normal is not None:
            normals = real_array("hit_normal", self.hit_normal)
            if normals.shape != (n, 3):
                raise ValueError(f"hit_normal must have shape ({n}, 3), got {normals.shape}")
            object.__setattr__(self, "hit_normal", read_only(normals))
        for name in ("angle_increment", "angle_min", "elevation", "range_min", "range_max", "time_increment",
                     "scan_time"):
            check_real(name, getattr(self, name))  # float() would take "50" and True
        gamma = float(self.angle_increment)
        if not (math.isfinite(gamma) and gamma > 0.0):
            raise ValueError(f"angle_increment must be a finite angle > 0 rad, got {self.angle_increment!r}")
        if not math.isfinite(float(self.angle_min)):
            raise ValueError(f"angle_min must be finite, got {self.angle_min!r}")
        if not -math.pi / 2 < float(self.elevation) < math.pi / 2:  # NaN too: every point would be NaN
            raise ValueError(f"elevation must be an angle in (-π/2, π/2) rad, got {self.elevation!r}")
        if not (float(self.range_min) >= 0.0 and float(self.range_min) < float(self.range_max)):
            raise ValueError(
                f"range_min must satisfy 0 <= range_min < range_max, got {self.range_min!r}, {self.range_max!r}"
            )
        for name in ("pose", "origin"):
            value = getattr(self, name)
            if value is not None:
                if isinstance(value, (str, bytes)) or not all(is_real(v) for v in value):
                    raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
                vec = tuple(float(v) for v in value)
                if len(vec) != 3 or not all(math.isfinite(v) for v in vec):
                    raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
                object.__setattr__(self, name, vec)

    def __len__(self) -> int:
        return int(self.ranges.shape[0])

    @property
    def bearings(self) -> np.ndarray:
        """(n,) float: bearing of each sample relative to the vehicle heading (rad)."""
        return self.angle_min + self.angle_increment * np.arange(len(self), dtype=np.float64)

    @property
    def valid(self) -> np.ndarray:
        """(n,) bool: finite range inside the limits with a finite positive variance."""
        with np.errstate(invalid="ignore"):
            return (
                np.isfinite(self.ranges)
                & (self.ranges >= self.range_min)
                & (self.ranges <= self.range_max)
                & np.isfinite(self.variances)
                & (self.variances > 0.0)
            )

    def sensor_xy(self) -> tuple[float, float]:
        """The sensor's position in the world plane (m): ``origin`` if set, else the pose."""
        if self.origin is not None:
            return self.origin[0], self.origin[1]
        if self.pose is not None:
            return self.pose[0], self.pose[1]
        return 0.0, 0.0

    def heading(self) -> float:
        return 0.0 if self.pose is None else self.pose[2]

    def points(self, ranges: np.ndarray | None = None) -> np.ndarray:
        """(n, 2) float: world-plane points of ``ranges`` (default the measured ones).

        Non-finite ranges give non-finite points; the caller masks them.
        """
        r = self.ranges if ranges is None else _vector("ranges", ranges, len(self))
        horizontal = r * math.cos(self.elevation)
        world_bearing = self.heading() + self.bearings
        x0, y0 = self.sensor_xy()
        with np.errstate(invalid="ignore"):
            return np.column_stack((x0 + horizontal * np.cos(world_bearing), y0 + horizontal * np.sin(world_bearing)))
