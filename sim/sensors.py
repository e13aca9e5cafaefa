"""Sensor presets: the paper's rotating 2-D ladar, a SICK-like 2-D, multi-beam ladars, a nodding 2-D.

A sensor is a set of *rings*.  Ring ``k`` sweeps azimuth at a fixed elevation
``elevations[k]`` in the sensor frame, with its own azimuth step
``azimuth_increments[k]`` and the field of view ``fov``; a nodding ladar's rings all
have elevation 0 and are tilted about the sensor's y axis by ``tilts[k]`` instead
(one nod position per ring).  Every ring is one :class:`gradedge.Scan`
(:mod:`gradedge.sim.multibeam`), so every ring is its own on-line stream for a detector: the
change in gradient of Section 2 does not depend on the elevation α.

Frames.  Sensor frame: x forward, y left, z up; azimuth counter-clockwise about
+z from +x; a ray of elevation e and azimuth φ points along
``(cos e cos φ, cos e sin φ, sin e)``.  The sensor is mounted on the vehicle at
``(mount_x, mount_y)`` (m, vehicle frame) and ``sensor_height`` above the world's
z = 0, rotated by ``mount_roll``, ``mount_pitch``, ``mount_yaw`` (rad; applied
about x, then y, then z: R = Rz(yaw) Ry(pitch) Rx(roll)); the vehicle pose is
``(x, y, heading)`` in the world.

Elevation tables (rings sorted from the lowest beam up; ring index = table index, as
the ROS drivers number rings):

``vlp16``
    Velodyne VLP-16 (Puck): 16 beams, -15° to +15° every 2° (VLP-16 User Manual,
    Velodyne LiDAR, rev. D, Table 9-1 "laser ID vs vertical angle"), 360°, 0.2° azimuth
    step at 10 Hz (the manual gives 0.1°-0.4° for 5-20 Hz).
``hdl32e``
    HDL-32E-like: 32 beams from -30.67° to +10.67°, evenly 1.33° apart (HDL-32E
    User's Manual, Velodyne LiDAR: "+10.67 to -30.67 degrees", "~1.33°" resolution;
    the real table is that to 0.01°), 360°, 0.16° at 10 Hz.
``os1_64``, ``os1_128``
    OS1-64/128-like: 64 / 128 beams spread uniformly over a 45° vertical field of
    view (-22.5° to +22.5°, Ouster OS1 datasheet: "45° vertical FoV", "uniform"
    beam spacing option), 2048 columns a turn (0.176°) at 10 Hz.  An OS1-128 then
    gives 128 × 2048 × 10 = 2.62 M samples/s, the rate ``benchmarks/multibeam.py``
    is held to.  "-like": real units carry per-unit calibrated tables.
``paper``
    The paper's scanner as the 2-D experiment simulates it (:class:`gradedge.sim.LadarConfig`
    defaults): one horizontal ring, 0.25°, 360°, AMCW noise, 3 mrad beam.
``sick``
    SICK LMS1xx-like 2-D: one ring, 0.5°, 270° (-135° to +135°).
``nodding``
    The paper's 2-D scanner on a nodding (pitching) head: 11 scan lines, pitched
    -10° to +10° every 2°, each a 270° line at 0.5°.

Noise: the multi-beam presets are time-of-flight sensors; they use the constant-σ
``gaussian`` model with σ = 1.5 cm (the VLP-16 manual's ±3 cm is read as 2σ).  The
2-D presets use the AMCW model of :mod:`gradedge.sim.noise_models`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from gradedge.errors import GradedgeError
from gradedge.sim.ladar import LadarConfig
from gradedge.sim.noise_models import NoiseModel, make_noise

__all__ = ["SensorConfig", "SensorError", "SENSOR_PRESETS", "sensor_preset", "MAX_RINGS", "rot_y", "rot_z"]

#: Most rings a sensor may have: checked up front (an OS1-128 has 128).
MAX_RINGS = 512

_DEG_KEYS = ("fov", "angle_min", "mount_roll", "mount_pitch", "mount_yaw", "beam_divergence")
_DEG_TUPLE_KEYS = ("elevations", "azimuth_increments", "tilts")


class SensorError(GradedgeError):
    """A sensor configuration that cannot be built; the message names the key."""


def _finite(name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
        raise SensorError(f"sensor {name} must be a finite number, got {v!r}")
    return float(v)


def _angles(name: str, values, n: int | None) -> tuple[float, ...]:
    if isinstance(values, (str, bytes)) or not hasattr(values, "__len__"):
        raise SensorError(f"sensor {name} must be a list of angles (rad), got {values!r}")
    out = tuple(_finite(f"{name}[{i}]", v) for i, v in enumerate(values))
    if n is not None and len(out) != n:
        raise SensorError(f"sensor {name} must have one angle per ring ({n}), got {len(out)}")
    return out


@dataclass(frozen=True)
class SensorConfig:
    """A ladar of one or more rings.  Angles in radians, lengths in metres.

    Attributes
    ----------
    name : str
    elevations : tuple of float
        Elevation of each ring in the sensor frame (rad), each in (-π/2, π/2); at
        least 1, at most :data:`MAX_RINGS`.
    azimuth_increments : tuple of float
        Azimuth step of each ring (rad), > 0; one value per ring.
    tilts : tuple of float or None
        Pitch of each ring's scan plane about the sensor's y axis (rad, positive
        tilts the forward beams down, as a pitch of the head does), a nodding
        ladar's nod positions; None: all 0.
    fov : float
        Azimuth field of view of every ring, in (0, 2π] (rad).
    angle_min : float or None
        Azimuth of each ring's first sample (rad); None → -fov/2.
    sensor_height : float or None
        Height of the sensor above world z = 0 (m); None: the scene's ``scan_height``.
    mount_x, mount_y : float
        Sensor position in the vehicle frame (m).
    mount_roll, mount_pitch, mount_yaw : float
        Mounting rotation (rad; R = Rz(yaw) Ry(pitch) Rx(roll)).
    range_min, range_max : float
        Limits (m).
    noise : NoiseModel or str or dict
        As :class:`gradedge.sim.LadarConfig`.
    beam_divergence : float or None, sub_rays : int or None
        As :class:`gradedge.sim.LadarConfig` (footprint spread in azimuth, within the ring).
    rate_hz : float
        Turns per second (> 0): the ``time`` field of a point cloud.
    """

    name: str = "custom"
    elevations: tuple = (0.0,)
    azimuth_increments: tuple = (math.radians(0.25),)
    tilts: tuple | None = None
    fov: float = 2.0 * math.pi
    angle_min: float | None = None
    sensor_height: float | None = None
    mount_x: float = 0.0
    mount_y: float = 0.0
    mount_roll: float = 0.0
    mount_pitch: float = 0.0
    mount_yaw: float = 0.0
    range_min: float = 0.5
    range_max: float = 60.0
    noise: NoiseModel | str | dict = "amcw"
    beam_divergence: float | None = None
    sub_rays: int | None = None
    rate_hz: float = 10.0

    def __post_init__(self):
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 - frozen: resolve in place
        if not isinstance(self.name, str) or not self.name:
            raise SensorError(f"sensor name must be a non-empty string, got {self.name!r}")
        el = _angles("elevations", self.elevations, None)
        if not 1 <= len(el) <= MAX_RINGS:
            raise SensorError(f"sensor elevations must list 1 to {MAX_RINGS} rings, got {len(el)}")
        for i, e in enumerate(el):
            if not -math.pi / 2 < e < math.pi / 2:
                raise SensorError(f"sensor elevations[{i}] must be in (-pi/2, pi/2) rad, got {e!r}")
        s("elevations", el)
        inc = _angles("azimuth_increments", self.azimuth_increments, len(el))
        s("azimuth_increments", inc)
        if self.tilts is not None:
            tilts = _angles("tilts", self.tilts, len(el))
            if any(not -math.pi / 2 < t < math.pi / 2 for t in tilts):
                raise SensorError(f"sensor tilts must each be in (-pi/2, pi/2) rad, got {tilts!r}")
            s("tilts", None if not any(tilts) else tilts)
        for k in ("mount_x", "mount_y", "mount_roll", "mount_pitch", "mount_yaw"):
            s(k, _finite(k, getattr(self, k)))
        if not (isinstance(self.rate_hz, (int, float)) and math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise SensorError(f"sensor rate_hz must be a finite number > 0 (turns/s), got {self.rate_hz!r}")
        s("rate_hz", float(self.rate_hz))
        try:
            s("noise", make_noise(self.noise))
        except (TypeError, ValueError) as exc:
            raise SensorError(f"sensor noise: {exc}") from None
        # Each ring must be a valid 2-D ladar: the checks (and the limits) of LadarConfig.
        try:
            rings = tuple(self._ring_config(k) for k in range(len(el)))
        except ValueError as exc:
            raise SensorError(f"sensor {self.name!r}: {exc}") from None
        s("angle_min", rings[0].angle_min)
        s("beam_divergence", rings[0].beam_divergence)
        s("sub_rays", rings[0].sub_rays)
        s("range_min", rings[0].range_min)
        s("range_max", rings[0].range_max)
        s("fov", rings[0].fov)
        object.__setattr__(self, "_rings", rings)
        total = sum(r.n_samples * r.sub_rays for r in rings)
        if total > 4_000_000:
            raise SensorError(f"sensor {self.name!r} casts {total} rays a sweep; at most 4,000,000: "
                              f"raise azimuth_increments or lower sub_rays")

    def _ring_config(self, k: int) -> LadarConfig:
        return LadarConfig(angle_increment=self.azimuth_increments[k], fov=self.fov, angle_min=self.angle_min,
                           elevation=self.elevations[k], sensor_height=self.sensor_height,
                           range_min=self.range_min, range_max=self.range_max, noise=self.noise,
                           beam_divergence=self.beam_divergence, sub_rays=self.sub_rays)

    # ----------------------------------------------------------------- derived
    @property
    def n_rings(self) -> int:
        return len(self.elevations)

    def ring(self, k: int) -> LadarConfig:
        """The 2-D ladar config of ring ``k`` (its elevation, step and the shared settings)."""
        return self._rings[k]

    @property
    def ring_samples(self) -> tuple[int, ...]:
        """Samples per sweep of each ring."""
        return tuple(r.n_samples for r in self._rings)

    @property
    def samples_per_second(self) -> float:
        """Samples a second at ``rate_hz`` (all rings)."""
        return float(sum(self.ring_samples)) * self.rate_hz

    @property
    def level(self) -> bool:
        """No mounting roll or pitch and no ring tilt: each ring is a cone about +z."""
        return self.mount_roll == 0.0 and self.mount_pitch == 0.0 and self.tilts is None

    def mount_rotation(self) -> np.ndarray:
        """(3, 3) float: sensor-to-vehicle rotation Rz(yaw) Ry(pitch) Rx(roll)."""
        return rot_z(self.mount_yaw) @ rot_y(self.mount_pitch) @ _rx(self.mount_roll)

    def height_for(self, scene) -> float:
        return self._rings[0].height_for(scene)

    # ----------------------------------------------------------------- (de)serialise
    @classmethod
    def from_dict(cls, d: dict) -> "SensorConfig":
        """From a TOML table; ``preset = "vlp16"`` starts from a preset, other keys
        override it.  Angles may be given in degrees under ``<name>_deg``
        (``elevations_deg = [...]``, ``mount_pitch_deg = 2``)."""
        d = dict(d)
        preset = d.pop("preset", None)
        known = {f.name for f in dataclasses.fields(cls)}
        base: dict = {}
        for k, v in d.items():
            if k.endswith("_deg") and k[:-4] in _DEG_KEYS + _DEG_TUPLE_KEYS:
                b = k[:-4]
                if b in d:
                    raise SensorError(f"give sensor {b} or {k}, not both")
                if b in _DEG_TUPLE_KEYS:
                    base[b] = tuple(math.radians(x) for x in _angles(k, v, None))
                else:
                    base[b] = math.radians(_finite(k, v))
            elif k in known:
                base[k] = v
            else:
                raise SensorError(f"unknown sensor parameter {k!r}; expected preset or one of "
                                  f"{', '.join(sorted(known))} (angles also as <name>_deg)")
        if preset is not None:
            return sensor_preset(preset, **base)
        return cls(**base)

    def to_dict(self) -> dict:
        """Resolved config (radians, noise as a dict) that :meth:`from_dict` reads back;
        None values are left out (TOML has no null)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["noise"] = self.noise.to_dict()
        for k in ("elevations", "azimuth_increments", "tilts"):
            if d[k] is not None:
                d[k] = list(d[k])
        return {k: v for k, v in d.items() if v is not None}


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a):
    """(3, 3) rotation by ``a`` (rad) about the y axis."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a):
    """(3, 3) rotation by ``a`` (rad) about the z axis."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _uniform(lo_deg: float, hi_deg: float, n: int) -> tuple[float, ...]:
    return tuple(math.radians(float(v)) for v in np.linspace(lo_deg, hi_deg, n))


_TOF = {"model": "gaussian", "sigma": 0.015}


def _multi(name, elevations, step_deg) -> dict:
    n = len(elevations)
    return dict(name=name, elevations=elevations, azimuth_increments=(math.radians(step_deg),) * n,
                noise=_TOF, beam_divergence=0.003, sub_rays=1, range_max=100.0)


#: name -> the keyword arguments of its :class:`SensorConfig` (unresolved, so that an
#: override of ``fov`` also moves the default ``angle_min``).
SENSOR_PRESETS = {
    "paper": dict(name="paper"),
    "sick": dict(name="sick", azimuth_increments=(math.radians(0.5),), fov=math.radians(270.0)),
    "nodding": dict(name="nodding", elevations=(0.0,) * 11, azimuth_increments=(math.radians(0.5),) * 11,
                    fov=math.radians(270.0), tilts=_uniform(-10.0, 10.0, 11)),
    "vlp16": _multi("vlp16", _uniform(-15.0, 15.0, 16), 0.2),
    "hdl32e": _multi("hdl32e", _uniform(-30.67, 10.67, 32), 0.16),
    "os1_64": _multi("os1_64", _uniform(-22.5, 22.5, 64), 360.0 / 2048),
    "os1_128": _multi("os1_128", _uniform(-22.5, 22.5, 128), 360.0 / 2048),
}


def sensor_preset(name: str, **overrides) -> SensorConfig:
    """The preset ``name`` (:data:`SENSOR_PRESETS`) with fields replaced by ``overrides``
    (unresolved: ``fov`` moves the default ``angle_min``)."""
    try:
        kw = dict(SENSOR_PRESETS[name])
    except (KeyError, TypeError):
        raise SensorError(f"unknown sensor preset {name!r}; known presets: {', '.join(sorted(SENSOR_PRESETS))}") \
            from None
    known = {f.name for f in dataclasses.fields(SensorConfig)}
    for k in overrides:
        if k not in known:
            raise SensorError(f"unknown sensor parameter {k!r}; expected one of {', '.join(sorted(known))}")
    kw.update(overrides)
    return SensorConfig(**kw)
