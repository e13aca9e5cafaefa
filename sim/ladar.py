"""A rotating 2-D ladar emulated by ray casting: geometry, AMCW noise, mixed pixels.

One sweep (:meth:`Ladar.scan`)
------------------------------
1. Sample ``i`` looks along bearing ``β_i = angle_min + i γ`` relative to the
   vehicle heading (counter-clockwise, 0 = heading), tilted up by the elevation
   α: direction ``(cos α cos(h + β), cos α sin(h + β), sin α)``, from the sensor at
   ``(x, y, h)``, h the resolved sensor height (:meth:`LadarConfig.height_for`:
   ``sensor_height``, or the scene's ``scan_height`` when that is None, the
   default).
2. The beam's footprint is sampled by ``sub_rays`` rays spread evenly across the
   full divergence angle *in the scan plane* (offsets ``δ_j`` in
   ``[-div/2, div/2]``, the middle one on the beam axis; a top-hat beam).
3. Each sub-ray that hits returns amplitude ``a_j = ρ cos ψ_j (1 m / r_j)² / m``
   (:mod:`gradedge.sim.noise_models`).
4. An AMCW ladar measures the phase of the *sum* of what it receives.  Each
   sub-return is a phasor ``a_j exp(i 4π r_j / λ)`` (λ = modulation wavelength,
   default c / 5 MHz ≈ 59.96 m, unambiguous range λ/2 ≈ 30 m); the sample's range
   is the phase of the sum::

       r = r_ref + λ/(4π) · arg Σ_j a_j exp(i 4π (r_j - r_ref) / λ)

   with r_ref the strongest sub-return's range, and its amplitude ``A = |Σ|``.
   Phase wrap-around (range ambiguity) is *not* modelled: the sensor is assumed
   to resolve it.  On one surface all r_j are close and r is their
   amplitude-weighted mean; when the footprint straddles a jump edge r lies in
   between (a *mixed pixel*), or outside when the phases nearly cancel.
5. The noise model turns (r, A) into a measured range and its variance
   (:mod:`gradedge.sim.noise_models`); too weak a return is a dropout.
6. REP 117: +inf no return (miss, dropout, beyond ``range_max``), -inf closer
   than ``range_min``.  Variances are NaN where the range is not finite.

Samples whose footprint's bearings meet none of the scene's bounding patches
(:meth:`World.bearing_intervals`) are misses by construction and are not cast:
the scan is byte-identical to casting every ray, and open sky, half of an outdoor
sweep, costs nothing.

Truth per sample comes from the beam-axis sub-ray: ``true_range`` (+inf for a
miss), ``object_id`` (-1), ``hit_normal`` (facing the sensor; NaN for a miss),
``incidence`` (rad, NaN for a miss).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from gradedge import Scan
from gradedge.sim.noise_models import IdealNoise, NoiseModel, make_noise
from gradedge.errors import GradedgeError
from gradedge.scenes.limits import MAX_EXTENT
from gradedge.sim.world import World

__all__ = ["LadarConfig", "Ladar", "ScanGeometry", "PoseError", "SPEED_OF_LIGHT", "combine_returns", "measure_returns"]

SPEED_OF_LIGHT = 299_792_458.0
_DEG_KEYS = ("angle_increment", "fov", "angle_min", "elevation", "beam_divergence")


# A sample that is not cast: no return, no truth (rows of Ladar.scan's per-sample table).
_MISS = np.array([math.inf, 0.0, math.inf, np.nan, np.nan, np.nan, np.nan])[:, None]


class PoseError(GradedgeError):
    """The sensor is inside an object: no sensible scan can be taken there."""


def _num(name, v, lo=None, lo_open=False, hi=None, hi_open=False):
    if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {v!r}")
    v = float(v)
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise ValueError(f"{name} must be {'>' if lo_open else '>='} {lo}, got {v!r}")
    if hi is not None and (v >= hi if hi_open else v > hi):
        raise ValueError(f"{name} must be {'<' if hi_open else '<='} {hi}, got {v!r}")
    return v


#: Limits checked when a config is made, so that an absurd setting fails at once with
#: the key named rather than after minutes, in a MemoryError or in a segfault of
#: Bullet's ray batch (100,001 sub-rays did that).
MAX_SUB_RAYS = 101
MAX_RAYS_PER_SWEEP = 1_000_000
#: Longest ray (m): Bullet returns hit fractions in single precision (about 1e-7 of the
#: ray), so past 10 km a hit is placed no better than a millimetre, and at 1e300 m
#: the scene vanishes.
MAX_RANGE = 10_000.0


@dataclass(frozen=True)
class LadarConfig:
    """Typed, validated ladar configuration.  Angles in radians, lengths in metres.

    Attributes
    ----------
    angle_increment : float
        γ, angle between samples; default 0.25° (1440 samples a full sweep).
    fov : float
        Field of view, in (0, 2π]; default 2π.  A full sweep has
        ``floor(2π/γ)`` samples with no duplicate at the seam; a partial one
        ``floor(fov/γ) + 1`` samples covering both ends.
    angle_min : float or None
        Bearing of sample 0 relative to the heading, in [-2π, 2π]; None → -fov/2.
    elevation : float
        α, tilt of the scan plane, in (-π/2, π/2); default 0 (horizontal).
    sensor_height : float or None
        Height of the sensor above z = 0 (m).  None (default): the scanned
        scene's ``scan_height``, the height its truth (``scene.truth``) is given
        at, resolved per scan by :meth:`height_for` and recorded in
        ``scan.meta["sensor_height"]``.  Kept None rather than resolved so that one
        config serves scenes of different heights; a number fixes the height (a
        raised sensor), and then truth at that height needs the scene loaded with
        ``scan_height`` equal to it (``gradedge.scenes.load(name, scan_height=h)``).
    range_min, range_max : float
        Limits (m), default 0.5 and 60.
    noise : NoiseModel or str or dict
        Preset name ("amcw" default, "ideal", "gaussian"), a dict
        ``{"model": ..., **params}`` or a model; stored as a model.
    beam_divergence : float or None
        Full beam divergence (rad).  None → 0 for "ideal" noise (line of sight,
        Fig. 3), else 3 mrad (a footprint of 3 cm at 10 m, mixed pixels at edges).
    sub_rays : int or None
        Odd number of rays across the footprint; None → 1 if the divergence is 0,
        else 5.
    modulation_wavelength : float
        λ of the AMCW modulation (m); default c / 5 MHz.
    """

    angle_increment: float = math.radians(0.25)
    fov: float = 2.0 * math.pi
    angle_min: float | None = None
    elevation: float = 0.0
    sensor_height: float | None = None
    range_min: float = 0.5
    range_max: float = 60.0
    noise: NoiseModel | str | dict = "amcw"
    beam_divergence: float | None = None
    sub_rays: int | None = None
    modulation_wavelength: float = SPEED_OF_LIGHT / 5e6

    def __post_init__(self):
        s = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 - frozen: resolve in place
        if isinstance(self.sub_rays, int) and not isinstance(self.sub_rays, bool) and self.sub_rays > MAX_SUB_RAYS:
            raise ValueError(f"sub_rays must be at most {MAX_SUB_RAYS} (rays per beam), got {self.sub_rays!r}")
        s("angle_increment", _num("angle_increment", self.angle_increment, lo=0.0, lo_open=True, hi=math.pi))
        s("fov", _num("fov", self.fov, lo=0.0, lo_open=True, hi=2.0 * math.pi + 1e-12))
        if self.fov < self.angle_increment and self.fov < 2.0 * math.pi - 1e-12:
            raise ValueError(f"fov must be at least angle_increment ({self.angle_increment}), got {self.fov!r}")
        s("angle_min", -self.fov / 2.0 if self.angle_min is None
          else _num("angle_min", self.angle_min, lo=-2.0 * math.pi, hi=2.0 * math.pi))
        s("elevation", _num("elevation", self.elevation, lo=-math.pi / 2, lo_open=True, hi=math.pi / 2, hi_open=True))
        if self.sensor_height is not None:
            try:
                # within the scenes' own coordinate bound, as a scene's scan_height is: a
                # sensor farther up sees nothing any scene can hold
                s("sensor_height", _num("sensor_height", self.sensor_height, lo=-MAX_EXTENT, hi=MAX_EXTENT))
            except ValueError:
                raise ValueError(f"sensor_height must be a finite number (m) within ±{MAX_EXTENT:g} (the scenes' "
                                 f"extent) or None (the scene's scan_height), got {self.sensor_height!r}") from None
        s("range_min", _num("range_min", self.range_min, lo=0.0))
        s("range_max", _num("range_max", self.range_max, lo=0.0, lo_open=True))
        if not self.range_max > self.range_min:  # either may be the one set wrong: name both
            raise ValueError(f"range_min must be below range_max: got range_min {self.range_min!r} and range_max "
                             f"{self.range_max!r}")
        if self.range_max > MAX_RANGE:
            raise ValueError(f"range_max must be at most {MAX_RANGE:g} m: Bullet's ray fractions are single "
                             f"precision, so longer rays lose the scene (got {self.range_max!r})")
        try:
            s("noise", make_noise(self.noise))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"noise: {exc}") from None
        if self.beam_divergence is None:
            s("beam_divergence", 0.0 if isinstance(self.noise, IdealNoise) else 0.003)
        s("beam_divergence", _num("beam_divergence", self.beam_divergence, lo=0.0, hi=0.1))
        if self.sub_rays is None:
            s("sub_rays", 1 if self.beam_divergence == 0.0 else 5)
        if not isinstance(self.sub_rays, int) or isinstance(self.sub_rays, bool) or self.sub_rays < 1 or self.sub_rays % 2 == 0:
            raise ValueError(f"sub_rays must be an odd integer >= 1 (one ray on the beam axis), got {self.sub_rays!r}")
        if self.sub_rays > 1 and self.beam_divergence == 0.0:
            raise ValueError("sub_rays > 1 needs beam_divergence > 0")
        s("modulation_wavelength", _num("modulation_wavelength", self.modulation_wavelength, lo=0.0, lo_open=True))
        rays = self.n_samples * self.sub_rays
        if rays > MAX_RAYS_PER_SWEEP:
            raise ValueError(f"a sweep of {self.n_samples} samples x {self.sub_rays} sub-rays = {rays} rays exceeds "
                             f"the limit of {MAX_RAYS_PER_SWEEP} rays per sweep: raise angle_increment or lower "
                             f"sub_rays")

    # ----------------------------------------------------------------- derived
    @property
    def full_sweep(self) -> bool:
        return self.fov >= 2.0 * math.pi - 1e-12

    @property
    def n_samples(self) -> int:
        """Samples per sweep."""
        if self.full_sweep:
            return int(math.floor(2.0 * math.pi / self.angle_increment + 1e-9))
        return int(math.floor(self.fov / self.angle_increment + 1e-9)) + 1

    def height_for(self, scene) -> float:
        """The sensor height (m) a scan of ``scene`` is taken at: ``sensor_height``,
        or ``scene.scan_height`` when that is None."""
        if self.sensor_height is not None:
            return self.sensor_height
        return float(scene.scan_height)

    def sub_ray_offsets(self) -> np.ndarray:
        """(sub_rays,) float: bearing offsets (rad) of the sub-rays; the middle one is 0."""
        m = self.sub_rays
        if m == 1:
            return np.zeros(1)
        return self.beam_divergence * (np.arange(m) / (m - 1) - 0.5)

    # ----------------------------------------------------------------- (de)serialise
    @classmethod
    def from_dict(cls, d: dict) -> "LadarConfig":
        """From a dict (e.g. a TOML table).  Angles may be given in degrees under
        ``<name>_deg`` (``angle_increment_deg = 0.25``) instead of radians."""
        known = {f.name for f in dataclasses.fields(cls)}
        kw = {}
        for k, v in d.items():
            if k.endswith("_deg") and k[:-4] in _DEG_KEYS:
                base = k[:-4]
                if base in d:
                    raise ValueError(f"give {base} or {k}, not both")
                kw[base] = math.radians(_num(k, v))
            elif k in known:
                kw[k] = v
            else:
                raise ValueError(f"unknown ladar parameter {k!r}; expected one of {', '.join(sorted(known))}"
                                 f" (angles also as <name>_deg)")
        return cls(**kw)

    def to_dict(self) -> dict:
        """Resolved configuration (radians; noise as a dict) that ``from_dict`` reads back.

        ``sensor_height`` is left out when None ("the scene's scan_height"): TOML has
        no null, and ``from_dict`` restores the None from its absence.
        """
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["noise"] = self.noise.to_dict()
        if d["sensor_height"] is None:
            del d["sensor_height"]
        return d


def combine_returns(r: np.ndarray, a: np.ndarray, hit: np.ndarray, k: float) -> tuple[np.ndarray, np.ndarray]:
    """Combined range and amplitude ((n,) each) of m sub-returns per sample ((m, n)
    ranges ``r``, amplitudes ``a``, ``hit`` mask): the sum of phasors a_j exp(i k dr_j)
    relative to the strongest sub-return (the first if tied; no wrap-around), its
    modulus the amplitude and its phase, over ``k``, the range offset."""
    m = r.shape[0]
    if m == 1:
        return r[0].copy(), a[0].copy()
    ref, best = r[0], a[0]
    for j in range(1, m):
        better = a[j] > best
        ref, best = np.where(better, r[j], ref), np.where(better, a[j], best)
    with np.errstate(invalid="ignore"):
        phase = np.where(hit, r - ref, 0.0)  # misses are inf: keep them out of the sum
    phase *= k
    ac, as_ = a * np.cos(phase), a * np.sin(phase)
    re, im = ac[0].copy(), as_[0].copy()
    for j in range(1, m):
        re += ac[j]
        im += as_[j]
    return ref + np.arctan2(im, re) / k, np.hypot(re, im)


def measure_returns(c: LadarConfig, r_comb: np.ndarray, amp: np.ndarray, rng: np.random.Generator):
    """Measured ranges and variances ((n,) each) of combined returns: no return (zero
    amplitude) or a dropped sample is +inf, beyond ``range_max`` +inf, below
    ``range_min`` -inf (REP 117), and the variance NaN wherever the range is not
    finite.  ``r_comb`` is set to inf where nothing returned (in place)."""
    returned = amp > 0.0
    r_comb[~returned] = math.inf
    measured, var, drop = c.noise.apply(r_comb, amp, rng)
    measured = np.where(returned & ~drop, measured, math.inf)
    measured[measured > c.range_max] = math.inf
    measured[np.isfinite(measured) & (measured < c.range_min)] = -math.inf
    var = np.where(np.isfinite(measured), var, np.nan)
    return measured, var


@dataclass(frozen=True, eq=False)
class ScanGeometry:
    """One sweep of a :class:`Ladar` from one pose before its noise (:meth:`Ladar.geometry`).

    Attributes
    ----------
    pose : (x, y, heading)
        The vehicle pose (m, m, rad).
    origin : (3,) float
        The sensor in the world (m), at its resolved height.
    combined_range, amplitude : (n,) float
        Each sample's phasor-sum range (m) and amplitude; amplitude 0 where nothing
        returned (the range is then not used).
    true_range, incidence, object_id, hit_normal
        The beam axis's truth, as :class:`gradedge.Scan` keeps it ((n,), (n,), (n,)
        int, (n, 3)).
    scene : gradedge.scenes.Scene
        The world's scene (its name, objects and labels go into the scan's meta).
    config : LadarConfig
        The config of the ladar that cast it: only that ladar measures it.
    """

    pose: tuple
    origin: np.ndarray
    combined_range: np.ndarray
    amplitude: np.ndarray
    true_range: np.ndarray
    incidence: np.ndarray
    object_id: np.ndarray
    hit_normal: np.ndarray
    scene: object
    config: object


class Ladar:
    """A simulated rotating ladar.

    ``Ladar(config)``, ``Ladar(**kwargs)`` (fields of :class:`LadarConfig`), or
    ``Ladar(config, **overrides)``; e.g. ``Ladar(angle_increment=..., noise="ideal")``.
    ``config`` may also be a dict for :meth:`LadarConfig.from_dict`.  Overrides
    replace fields of the *resolved* config: ``Ladar(LadarConfig(), noise="ideal")``
    keeps the 3 mrad beam of the AMCW default; pass ``beam_divergence=0`` as well
    for line of sight.
    """

    def __init__(self, config: LadarConfig | dict | None = None, **kwargs):
        if config is None:
            config = LadarConfig(**kwargs)
        else:
            if isinstance(config, dict):
                config = LadarConfig.from_dict(config)
            if kwargs:
                config = dataclasses.replace(config, **kwargs)
        self.config: LadarConfig = config
        c = config
        n, m = c.n_samples, c.sub_rays
        self._bearings = c.angle_min + c.angle_increment * np.arange(n, dtype=np.float64)
        self._offsets = c.sub_ray_offsets()
        self._axis = m // 2
        self._k = 4.0 * math.pi / c.modulation_wavelength
        # Directions at heading 0, sub-ray-major ((m, n): row j is sub-ray j of every
        # sample), so that per-sample quantities broadcast along the fast axis and the
        # beam-axis rays are one contiguous block; a scan rotates them (cheaper than
        # 2 n m cos/sin).
        az = self._offsets[:, None] + self._bearings[None, :]
        self._cos0, self._sin0 = np.cos(az), np.sin(az)
        self._meta_config = c.to_dict()
        self._meta_noise = c.noise.to_dict()
        self._all_normals = False  # tests: parse every sub-ray's normal instead of reusing the axis's
        self._cull = True  # tests: cast every sample's rays, not only those that may meet the scene

    @property
    def bearings(self) -> np.ndarray:
        """(n,) float: sample bearings relative to the heading (rad)."""
        return self._bearings.copy()

    def _rotated(self, heading: float, samples: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """x and y ((m, k) float) and the constant z of the unit directions of the
        sub-rays of ``samples`` ((k,) int; None: all n)."""
        c = self.config
        ch, sh = math.cos(heading), math.sin(heading)
        ce, se = math.cos(c.elevation), math.sin(c.elevation)
        cos0, sin0 = (self._cos0, self._sin0) if samples is None else (
            self._cos0.take(samples, axis=1), self._sin0.take(samples, axis=1))  # take gives C order: faster below
        dx = ch * cos0 - sh * sin0  # cos(h + az)
        dy = sh * cos0 + ch * sin0  # sin(h + az)
        if ce != 1.0:
            dx *= ce
            dy *= ce
        return dx, dy, se

    def directions(self, heading: float) -> np.ndarray:
        """(n, m, 3) float: unit direction of every sub-ray for a vehicle heading (rad)."""
        dx, dy, dz = self._rotated(heading)
        out = np.empty(dx.shape[::-1] + (3,))
        out[..., 0], out[..., 1], out[..., 2] = dx.T, dy.T, dz
        return out

    def _incidence(self, hits, r, obj, hit, dx, dy, dz) -> tuple[np.ndarray, np.ndarray]:
        """cos ψ of every sub-ray ((m, n), 0 for a miss) and the beam-axis normals ((3, n), NaN for a miss).

        ``r``, ``obj``, ``hit``, ``dx``, ``dy`` are (m, n), sub-ray-major; the rays in
        ``hits`` are sample-major (ray ``i m + j`` is sub-ray j of sample i); ``dz`` is
        the directions' common z.

        Parsing PyBullet's result tuples is the harness's main cost, so only hits
        are parsed, and an off-axis sub-ray reuses the beam axis's normal when it
        hit the same object *on the axis hit's plane* (its range equals the range
        predicted on that plane to 1e-9 relative): then it lies on the same planar
        facet or a coplanar one and the normal is the same.  Others (an edge, a
        crease, a curved trunk's next facet, a rough rock) are parsed exactly.
        """
        m, n = r.shape
        ax = self._axis
        if hits.normal is not None:
            nrm = hits.normal.reshape(n, m, 3).transpose(1, 0, 2)
            cos = -(nrm[..., 0] * dx + nrm[..., 1] * dy + nrm[..., 2] * dz)
            n_ax = nrm[ax].T
        else:
            axis_hit = np.flatnonzero(hit[ax])
            n_ax_t = np.full((3, n), np.nan)  # components as rows: they broadcast over (m, n) cheaply
            n_ax_t[:, axis_hit] = hits.normals_at(axis_hit * m + ax).T
            nx, ny, nz = n_ax_t
            den = nx * dx + ny * dy + nz * dz  # n_ax · d_j (< 0: the normal faces the sensor)
            cos = -den
            if m > 1:
                with np.errstate(invalid="ignore", divide="ignore"):
                    # plane through the axis hit: n·(x - o) = r_ax (n·d_ax); sub-ray j meets it at r_pred
                    r_pred = (r[ax] * den[ax]) / den
                    same = hit & (obj == obj[ax]) & (np.abs(r - r_pred) <= 1e-9 * r)
                need = hit & ~same
                need[ax] = False
                idx = np.flatnonzero(need)  # j n + i, in the order cos[need] takes them
                if idx.size:
                    nn = hits.normals_at(idx % n * m + idx // n)
                    cos[need] = -(nn[:, 0] * dx[need] + nn[:, 1] * dy[need] + nn[:, 2] * dz)
            n_ax = n_ax_t
        cos = np.where(hit, np.minimum(np.maximum(cos, 0.0), 1.0), 0.0)  # np.clip's wrapper costs more
        return cos, n_ax

    def _samples(self, world: World, x: float, y: float, heading: float) -> np.ndarray | None:
        """Sorted indices ((k,) int) of the samples whose footprint may meet the scene; None: all.

        A sample's sub-rays span its bearing ± half the divergence; the sample is
        kept if that span meets one of :meth:`World.bearing_intervals` (1e-9 rad
        of slack for rounding).  The others are misses by construction and are not
        cast: open sky is often half an outdoor sweep, and a ray that hits nothing
        still costs Bullet about 40 % of one that hits.
        """
        if not self._cull:
            return None
        c = self.config
        iv = world.bearing_intervals((x, y))
        if iv is None:
            return None
        lo, hi = iv
        n, g = c.n_samples, c.angle_increment
        turn = 2.0 * math.pi / g  # a full turn, in samples
        slack = (c.beam_divergence / 2.0 + 1e-9) / g
        # each interval in samples from sample 0's bearing, its start brought into [0, turn)
        heading = math.atan2(math.sin(heading), math.cos(heading))  # as the rays' rotation sees it
        u = np.remainder((lo - heading - c.angle_min) / g - slack, turn)
        v = u + (hi - lo) / g + 2.0 * slack
        # Kept: i in [ceil u, floor v] and, past a full turn, i in [0, floor(v - turn)].  A
        # difference array counts the intervals over each sample; an empty interval adds
        # and removes at the same index.
        first = np.minimum(np.ceil(u), n).astype(np.int64)
        last = np.minimum(np.floor(v), n - 1).astype(np.int64) + 1
        wrap = np.maximum(np.minimum(np.floor(v - turn), n - 1), -1).astype(np.int64) + 1
        cover = np.bincount(first, minlength=n + 1) - np.bincount(last, minlength=n + 1) \
            - np.bincount(wrap, minlength=n + 1)
        cover[0] += lo.shape[0]
        samples = np.flatnonzero(np.cumsum(cover[:n]) > 0)
        return None if samples.shape[0] == n else samples

    def _plan(self, world: World, x: float, y: float, heading: float):
        """What a sweep casts: the kept samples ((k,) int or None: all), the x and y
        ((m, k)) and z of their sub-rays' directions, and those directions packed
        sample-major ((k m, 3): ray ``i m + j`` is sub-ray j of the i-th kept sample;
        Bullet casts neighbouring rays in a row about 6 % faster than sub-ray-major)."""
        samples = self._samples(world, x, y, heading)
        dx, dy, dz = self._rotated(heading, samples)
        dirs = np.empty((dx.shape[1], dx.shape[0], 3))
        dirs[..., 0], dirs[..., 1], dirs[..., 2] = dx.T, dy.T, dz
        return samples, dx, dy, dz, dirs.reshape(-1, 3)

    def rays(self, world: World, pose) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """The rays :meth:`scan` casts from ``pose``, in its order: origin (3,), unit
        directions ((k m, 3), ray ``i m + j`` is sub-ray j of the i-th kept sample)
        and the kept samples ((k,) int, sorted; None: all n)."""
        x, y, heading = self._pose(pose)
        samples, _, _, _, dirs = self._plan(world, x, y, heading)
        return np.array([x, y, self.config.height_for(world.scene)]), dirs, samples

    @staticmethod
    def _pose(pose) -> tuple[float, float, float]:
        try:
            ok = len(pose) == 3 and all(math.isfinite(float(v)) for v in pose)
        except (TypeError, ValueError):  # not a sequence, or not of numbers ('abc')
            ok = False
        if not ok:
            raise ValueError(f"pose must be 3 finite numbers (x, y, heading), got {pose!r}")
        x, y, heading = (float(v) for v in pose)
        return x, y, heading

    def scan(self, world: World, pose, rng: np.random.Generator | None = None) -> Scan:
        """One sweep from vehicle pose ``(x, y, heading)`` (m, m, rad).

        ``rng`` is the only source of randomness (may be None for the ideal noise
        model).  Raises :class:`PoseError` if the sensor is inside an object.
        The sensor height is :meth:`LadarConfig.height_for` the world's scene; it is
        the scan's ``origin[2]`` and ``meta["sensor_height"]``.  The same as
        ``measure(geometry(world, pose), rng)``.
        """
        if rng is not None:  # a wrong type before the cast (None: the draw says, after the pose's own checks)
            self.config.noise.check_rng(rng)
        return self._measure(self.geometry(world, pose), rng, copy=False)  # the geometry is dropped: no copies

    def geometry(self, world: World, pose) -> "ScanGeometry":
        """Steps 1-4 of a sweep from ``pose`` (module docstring): the cast and the phasor
        sum, everything before the noise.  Deterministic: realisations of one pose differ
        only in :meth:`measure`'s draws, so a caller making several casts it once.
        Raises :class:`PoseError` if the sensor is inside an object."""
        c = self.config
        x, y, heading = self._pose(pose)
        height = c.height_for(world.scene)
        origin = np.array([x, y, height])
        inside = world.inside(origin)
        if inside >= 0:
            o = world.scene.objects[inside]
            raise PoseError(f"pose ({x:g}, {y:g}) at sensor height {height:g} m is inside object "
                            f"{o.name!r} ({o.kind}) of scene {world.scene.name!r}")
        n, m = c.n_samples, c.sub_rays
        # Only samples that may meet the scene are cast and modelled; the rest are misses.
        samples, dx, dy, dz, dirs = self._plan(world, x, y, heading)
        kept = dx.shape[1]
        hits = world.cast(origin, dirs, c.range_max, normals=self._all_normals)
        # the model works sub-ray-major, (m, k): per-sample values broadcast along rows
        r = np.ascontiguousarray(hits.distance.reshape(kept, m).T)
        obj = np.ascontiguousarray(hits.object_id.reshape(kept, m).T)
        hit = obj >= 0
        ax = self._axis
        # incidence ψ: angle between the surface normal (facing the sensor) and the reversed ray
        cos_inc, n_ax = self._incidence(hits, r, obj, hit, dx, dy, dz)
        del hits  # everything is parsed: free PyBullet's per-ray tuples now
        # Amplitude per sub-ray: A = ρ cos ψ (1 m / r)² / m (gradedge.sim.noise_models); 0 for a miss
        # (cos ψ is 0 there, r is inf; object -1 picks a finite ρ).
        a = (world.scene.reflectances / m)[obj] * cos_inc / (r * r)
        # per kept sample: combined range, amplitude, true range, incidence, axis normal (3)
        per = np.empty((7, kept))
        per[0], per[1] = combine_returns(r, a, hit, self._k)
        per[2] = r[ax]
        with np.errstate(invalid="ignore"):
            per[3] = np.where(hit[ax], np.arccos(cos_inc[ax]), np.nan)
        per[4:] = n_ax
        if samples is None:
            full, object_id = per, obj[ax]
        else:  # back to all n samples; the others are misses
            full = np.empty((7, n))
            full[:] = _MISS
            full[:, samples] = per
            object_id = np.full(n, -1, dtype=np.int64)
            object_id[samples] = obj[ax]
        return ScanGeometry(pose=(x, y, heading), origin=origin, combined_range=full[0], amplitude=full[1],
                            true_range=full[2], incidence=full[3], object_id=object_id,
                            hit_normal=np.ascontiguousarray(full[4:].T), scene=world.scene, config=c)

    def measure(self, geometry: "ScanGeometry", rng: np.random.Generator | None = None) -> Scan:
        """Steps 5-6 (module docstring) on a :meth:`geometry` of this ladar: the noise
        from ``rng``, REP 117's limits, the scan.  ``geometry`` is not changed: the scan
        owns copies of its arrays."""
        return self._measure(geometry, rng, copy=True)

    def _measure(self, geometry: "ScanGeometry", rng, copy: bool) -> Scan:
        c = self.config
        g = geometry
        if g.config is not c and g.config != c:
            raise ValueError("measure: this geometry was cast by a ladar of another config (Ladar.geometry of "
                             "the same ladar measures it)")
        keep = np.copy if copy else (lambda a: a)
        measured, var = measure_returns(c, g.combined_range.copy(), g.amplitude, rng)
        scene = g.scene
        meta = {
            "simulator": "sim.Ladar",
            "scene": scene.name,
            "noise": dict(self._meta_noise),
            "ladar": dict(self._meta_config, noise=dict(self._meta_noise)),
            "amplitude_model": "A = rho cos(incidence) (1 m / r)^2, split over sub-rays; phasor sum",
            "object_names": [o.name for o in scene.objects],
            "object_labels": scene.labels,
            "full_sweep": c.full_sweep,
            "sensor_height": c.height_for(scene),  # resolved: the height truth and visibility must use
        }
        return Scan(
            ranges=measured,
            variances=var,
            angle_min=c.angle_min,
            angle_increment=c.angle_increment,
            range_min=c.range_min,
            range_max=c.range_max,
            intensities=keep(g.amplitude),
            pose=g.pose,
            origin=tuple(g.origin),
            elevation=c.elevation,
            true_range=keep(g.true_range),
            object_id=keep(g.object_id),
            hit_normal=keep(g.hit_normal),
            incidence=keep(g.incidence),
            meta=meta,
        )
