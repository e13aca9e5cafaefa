"""Planar pose tracks and transform chains, for giving bag scans the pose of their stamp.

Pure numpy; the bag reader (:mod:`gradedge.io.rosbag`) fills them from
``nav_msgs/Odometry`` or ``tf2_msgs/TFMessage`` messages.

Everything is planar (SE(2)): a pose is ``(x, y, yaw)`` in m, m, rad; of a 3-D
transform only the translation's x, y (and z, kept for the sensor's height) and the
rotation's yaw about +z are used — roll and pitch are dropped, which is right for a
ground robot with a level scanner and wrong otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PoseTrack", "yaw_of_quaternion", "compose", "relative"]


def yaw_of_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Rotation about +z (rad, in (-π, π]) of the unit quaternion ``(x, y, z, w)``
    (ZYX Euler yaw; a quaternion that is not unit length is normalised by atan2)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def compose(a, b) -> tuple[float, float, float]:
    """a ⊕ b for planar poses ``(x, y, yaw)``: pose b given in the frame of pose a."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], math.remainder(a[2] + b[2], math.tau))


def relative(a, b) -> tuple[float, float, float]:
    """a⁻¹ ⊕ b: pose b in the frame of pose a."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return (c * dx + s * dy, -s * dx + c * dy, math.remainder(b[2] - a[2], math.tau))


@dataclass(frozen=True)
class PoseTrack:
    """A planar trajectory sampled at increasing stamps, interpolated in between.

    Attributes
    ----------
    stamps : (n,) float
        Seconds, strictly increasing, finite; n >= 1.
    poses : (n, 3) float
        ``(x, y, yaw)`` at each stamp (m, m, rad), finite.

    :meth:`from_samples` builds one from samples in any order.
    """

    stamps: np.ndarray
    poses: np.ndarray

    def __post_init__(self):
        t = np.asarray(self.stamps, dtype=np.float64)
        p = np.asarray(self.poses, dtype=np.float64)
        if t.ndim != 1 or t.shape[0] == 0:
            raise ValueError(f"stamps must be a non-empty 1-D array, got shape {t.shape}")
        if p.shape != (t.shape[0], 3):
            raise ValueError(f"poses must have shape ({t.shape[0]}, 3), got {p.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
            raise ValueError("stamps and poses must be finite")
        if t.shape[0] > 1 and not np.all(np.diff(t) > 0.0):
            raise ValueError("stamps must be strictly increasing")
        object.__setattr__(self, "stamps", t)
        object.__setattr__(self, "poses", p)

    @classmethod
    def from_samples(cls, stamps, poses) -> tuple["PoseTrack", int]:
        """A track from samples in any order; of several samples at one stamp the
        first in the given order is kept.  Returns ``(track, duplicates_dropped)``."""
        t = np.asarray(stamps, dtype=np.float64)
        p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        order = np.argsort(t, kind="stable")
        t, p = t[order], p[order]
        keep = np.ones(t.shape[0], dtype=bool)
        keep[1:] = np.diff(t) > 0.0
        return cls(t[keep], p[keep]), int(np.count_nonzero(~keep))

    def __len__(self) -> int:
        return int(self.stamps.shape[0])

    @property
    def start(self) -> float:
        return float(self.stamps[0])

    @property
    def end(self) -> float:
        return float(self.stamps[-1])

    def at(self, stamp: float) -> tuple[float, float, float] | None:
        """The pose at ``stamp`` (s): linear in x and y, along the shorter arc in yaw,
        between the samples either side; ``None`` outside ``[start, end]`` (no
        extrapolation) or for a non-finite stamp."""
        t = float(stamp)
        if not (math.isfinite(t) and self.start <= t <= self.end):
            return None
        i = int(np.searchsorted(self.stamps, t, side="right")) - 1
        if i >= len(self) - 1:
            return tuple(float(v) for v in self.poses[-1])
        t0, t1 = self.stamps[i], self.stamps[i + 1]
        f = (t - t0) / (t1 - t0)
        a, b = self.poses[i], self.poses[i + 1]
        yaw = a[2] + f * math.remainder(b[2] - a[2], math.tau)
        return (float(a[0] + f * (b[0] - a[0])), float(a[1] + f * (b[1] - a[1])), math.remainder(yaw, math.tau))
