"""Range noise models: the variance of each sample from its received amplitude.

Amplitude (all models share it, computed by :class:`gradedge.sim.Ladar`)::

    A = ρ · cos(ψ) · (r₀ / r)²,   r₀ = 1 m

with ρ the reflectance, ψ the incidence angle and r the range (m): a diffuse
(Lambertian) target filling the beam.  A is dimensionless; a white target (ρ = 1)
at 1 m, normal incidence, gives A = 1.  With sub-rays, each sub-ray carries
``A / sub_rays`` and the phasors are summed (:mod:`gradedge.sim.ladar`).

AMCW model (``"amcw"``, the default)
    A phase-measuring ladar's range noise grows as the received amplitude falls
    (shot noise on the phase; Adams & Probert's AMCW analysis)::

        σ_r² = σ₀² + (k / A)²

    σ₀ = 3 mm is the floor (electronics, quantisation); k = 1.7e-5 m sets the
    amplitude-limited part.  For ρ = 0.5 at normal incidence that gives
    σ_r ≈ 3 mm at 5 m, 4.5 mm at 10 m, 1.4 cm at 20 m and 3.1 cm at 30 m.
    A sample whose amplitude is below ``min_amplitude`` = 1e-4 is a dropout
    (+inf, no return): ρ = 0.5 at normal incidence drops beyond ~70 m, at 30 m
    beyond ~79° incidence.  The noise is Gaussian, drawn with exactly the
    returned variance.

Ideal model (``"ideal"``)
    Noise-free line of sight (Fig. 3): the range is the true range.  The reported
    variance is a fixed floor ``variance`` = 1e-6 m² (σ = 1 mm), *not* the
    variance the (zero) noise was drawn with: the detector's Eq. 10 needs a
    finite positive variance, and 1 mm keeps its gate tight.  No dropouts.

Gaussian model (``"gaussian"``)
    Constant σ (Gazebo / CARLA style), for comparison; no dropouts.

Time-of-flight model (``"tof"``, :class:`TofNoise`)
    A pulsed scanner as ``gradedge twin`` measured the shared real log's (fr079, an
    indoor SICK LMS): σ(r) = 5.9 mm + 1.83 mm/m · r with a heavy tail (1.9 % of samples
    drawn with σ = 8.7 cm), ranges rounded to the log's 1 cm, and no-returns where the
    real sensor has them — mostly close in (6 % below 1 m, 0.3 % beyond 3 m) and beside
    range jumps (×1.7 + 1 %), in runs of a few beams rather than one by one.  It does not
    depend on the amplitude; the beam footprint's mixed pixels are the ladar's.

Every model draws a fixed number of values per sample from the generator passed in,
whatever the geometry (one standard normal; ``"tof"`` also two uniforms), so a seed
fixes the noise sequence.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

__all__ = ["NoiseModel", "AmcwNoise", "IdealNoise", "GaussianNoise", "TofNoise", "NOISE_PRESETS", "make_noise"]


class NoiseModel:
    """Interface: ``apply(ranges, amplitude, rng) -> (measured, variance, dropout)``.

    ranges, amplitude : (n,) float; ranges may be +inf where there is no return
    (amplitude 0 there).  Returns measured (n,) float, variance (n,) float (m²),
    dropout (n,) bool (returns too weak to measure).  Subclasses are frozen
    dataclasses with a ``name`` and float parameters so that ``to_dict`` /
    :func:`make_noise` round-trip.
    """

    name = "abstract"
    deterministic = False

    def variance(self, ranges: np.ndarray, amplitude: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def dropout(self, amplitude: np.ndarray) -> np.ndarray:
        return np.zeros(amplitude.shape, dtype=bool)

    def check_rng(self, rng) -> None:
        """A ``TypeError`` unless ``rng`` is a Generator or None (a seed passed as ``rng``
        failed deep in the draw, naming neither); a ``ValueError`` for None where this model
        draws."""
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator (np.random.default_rng(seed)) or None, "
                            f"got {type(rng).__name__}")
        if rng is None and not self.deterministic:
            raise ValueError(f"noise model {self.name!r} needs a numpy.random.Generator (rng)")

    def apply(self, ranges: np.ndarray, amplitude: np.ndarray, rng: np.random.Generator | None):
        self.check_rng(rng)
        var = self.variance(ranges, amplitude)
        if self.deterministic:
            return ranges.copy(), var, self.dropout(amplitude)
        z = rng.standard_normal(ranges.shape[0])  # one draw per sample, always
        with np.errstate(invalid="ignore"):
            measured = ranges + np.sqrt(var) * z
        return measured, var, self.dropout(amplitude)

    def to_dict(self) -> dict:
        return {"model": self.name, **asdict(self)}


#: A range σ the simulator takes (m), the bounds of ``--range-sigma`` on real logs
#: (gradedge.io.variance): below 1 µm σ² nears the float range (1e-200 made every
#: variance 0, every sample invalid), above 10 m no gate of a 60 m scan means anything
#: and 1e300 overflowed in the noise draw.
SIGMA_MIN, SIGMA_MAX = 1e-6, 10.0
#: Nonzero AMCW parameters: sigma0 and k (m at unit amplitude) as a σ; min_amplitude
#: is a fraction of a unit return.
_AMCW_RANGE = {"sigma0": (SIGMA_MIN, SIGMA_MAX), "k": (SIGMA_MIN * 1e-3, SIGMA_MAX), "min_amplitude": (1e-12, 1.0)}


def _check_scale(name: str, v: float, lo: float, hi: float) -> None:
    """0 is allowed where the caller allows it; a nonzero value must lie in [lo, hi]."""
    if v != 0.0 and not lo <= v <= hi:
        raise ValueError(f"{name} must be 0 or in [{lo:g}, {hi:g}], got {v!r}")


@dataclass(frozen=True)
class AmcwNoise(NoiseModel):
    """σ_r² = σ₀² + (k / A)²; dropout below ``min_amplitude``.  See module docstring."""

    sigma0: float = 0.003
    k: float = 1.7e-5
    min_amplitude: float = 1e-4
    name = "amcw"

    def __post_init__(self):
        for f in ("sigma0", "k", "min_amplitude"):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"amcw noise: {f} must be a finite number >= 0, got {v!r}")
            _check_scale(f"amcw noise: {f}", v, *_AMCW_RANGE[f])
        if self.sigma0 == 0.0 and self.k == 0.0:
            raise ValueError("amcw noise: sigma0 and k cannot both be 0 (zero variance)")

    def variance(self, ranges, amplitude):
        with np.errstate(divide="ignore"):
            return self.sigma0**2 + (self.k / amplitude) ** 2

    def dropout(self, amplitude):
        return amplitude < self.min_amplitude


@dataclass(frozen=True)
class IdealNoise(NoiseModel):
    """No noise; reports a fixed variance floor (m²) so the detector has a valid σ_r²."""

    variance_floor: float = 1e-6
    name = "ideal"
    deterministic = True

    def __post_init__(self):
        v = self.variance_floor
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
            raise ValueError(f"ideal noise: variance_floor must be a finite number > 0, got {v!r}")
        _check_scale("ideal noise: variance_floor", v, SIGMA_MIN**2, SIGMA_MAX**2)

    def variance(self, ranges, amplitude):
        return np.full(ranges.shape, self.variance_floor)


@dataclass(frozen=True)
class GaussianNoise(NoiseModel):
    """Constant σ (m), no dropouts."""

    sigma: float = 0.01
    name = "gaussian"

    def __post_init__(self):
        v = self.sigma
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
            raise ValueError(f"gaussian noise: sigma must be a finite number > 0, got {v!r}")
        _check_scale("gaussian noise: sigma", v, SIGMA_MIN, SIGMA_MAX)

    def variance(self, ranges, amplitude):
        return np.full(ranges.shape, self.sigma**2)


@dataclass(frozen=True)
class TofNoise(NoiseModel):
    """A time-of-flight scanner's range noise and no-returns, as measured on a real log.

    Range: σ(r) = ``sigma0`` + ``slope`` · r (m); a share ``tail_fraction`` of the samples
    is drawn with σ = ``tail_sigma`` instead (the real residuals' heavy tail); the range is
    then rounded to ``quantum`` (m; 0: not rounded).  The reported variance is σ(r)², what a
    data sheet gives: the tail is not in it, as a real sensor does not report it either.

    No return: a returned sample is dropped with probability
    P = ``drop_floor`` + ``drop_close`` · exp(−r / ``drop_close_range``), and
    ``edge_factor`` · P + ``edge_extra`` within ``edge_beams`` samples of a range jump (two
    neighbours more than ``jump`` m apart, or a return beside none).  Samples are dropped
    in runs: one uniform decides a block of ``burst`` consecutive samples, each dropped when
    it falls below its own P (the real no-returns come 4-5 beams at a time, on the same
    surfaces).

    The defaults are ``gradedge twin``'s fit on the shared log fr079 (its even scans;
    ``twin_fit.json``: ``sigma_fit`` and the ``dropout`` table's range and near-jump
    marginals, rounded).  Draws per sample, always: a standard normal, then a uniform
    (the tail), then a uniform (the no-returns).
    """

    sigma0: float = 0.0059
    slope: float = 0.00183
    tail_fraction: float = 0.019
    tail_sigma: float = 0.087
    quantum: float = 0.01
    drop_floor: float = 0.003
    drop_close: float = 0.118
    drop_close_range: float = 0.64
    edge_factor: float = 1.7
    edge_extra: float = 0.0105
    edge_beams: float = 2.0
    jump: float = 0.3
    burst: float = 4.0
    name = "tof"

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"tof noise: {f.name} must be a finite number >= 0, got {v!r}")
        for f in ("sigma0", "tail_sigma", "quantum"):
            _check_scale(f"tof noise: {f}", getattr(self, f), SIGMA_MIN, SIGMA_MAX)
        if self.sigma0 == 0.0:
            raise ValueError("tof noise: sigma0 must be > 0 (zero variance at zero range)")
        for f in ("tail_fraction", "drop_floor", "drop_close"):
            if getattr(self, f) > 1.0:
                raise ValueError(f"tof noise: {f} is a probability: at most 1, got {getattr(self, f)!r}")
        if self.drop_close_range == 0.0 and self.drop_close > 0.0:
            raise ValueError("tof noise: drop_close_range must be > 0 where drop_close is")
        if self.burst < 1.0 or self.burst != int(self.burst) or self.edge_beams != int(self.edge_beams):
            raise ValueError(f"tof noise: burst (>= 1) and edge_beams must be whole numbers, got {self.burst!r}, "
                             f"{self.edge_beams!r}")

    def variance(self, ranges, amplitude):
        with np.errstate(invalid="ignore"):
            s = self.sigma0 + self.slope * ranges
        return s * s

    def drop_probability(self, ranges: np.ndarray) -> np.ndarray:
        """(n,) float: P(no return) of each returned sample of a scan's ``ranges`` (m,
        +inf where nothing returned; 0 there)."""
        r = np.asarray(ranges, dtype=np.float64)
        ret = np.isfinite(r)
        with np.errstate(over="ignore", invalid="ignore"):
            close = self.drop_close * np.exp(-r / self.drop_close_range) if self.drop_close else 0.0
        p = np.where(ret, self.drop_floor + close, 0.0)
        n = r.size
        if n > 1:
            with np.errstate(invalid="ignore"):
                jump = (np.abs(np.diff(r)) > self.jump) | (ret[1:] != ret[:-1])  # between i and i + 1
            near = np.zeros(n, dtype=bool)
            w = int(self.edge_beams)
            for e in np.flatnonzero(jump):
                near[max(e - w, 0):e + 2 + w] = True  # both sides of the jump are at 0 beams
            p = np.where(near & ret, self.edge_factor * p + self.edge_extra, p)
        return np.minimum(p, 1.0)

    def apply(self, ranges, amplitude, rng):
        self.check_rng(rng)
        n = ranges.shape[0]
        var = self.variance(ranges, amplitude)
        z = rng.standard_normal(n)
        tail = rng.random(n) < self.tail_fraction
        u = rng.random(n)
        block = (np.arange(n) // int(self.burst)) * int(self.burst)  # each sample's block's first sample
        with np.errstate(invalid="ignore"):
            measured = ranges + np.where(tail, self.tail_sigma, np.sqrt(var)) * z
            if self.quantum:
                measured = np.round(measured / self.quantum) * self.quantum
        return measured, var, u[block] < self.drop_probability(ranges)


NOISE_PRESETS = {"amcw": AmcwNoise, "ideal": IdealNoise, "gaussian": GaussianNoise, "tof": TofNoise}


def make_noise(spec) -> NoiseModel:
    """A noise model from a preset name, a dict ``{"model": name, **params}`` or a model."""
    if isinstance(spec, NoiseModel):
        return spec
    if isinstance(spec, str):
        if spec not in NOISE_PRESETS:
            raise ValueError(f"noise: unknown preset {spec!r}; expected one of {', '.join(NOISE_PRESETS)}")
        return NOISE_PRESETS[spec]()
    if isinstance(spec, dict):
        d = dict(spec)
        name = d.pop("model", None)
        if name not in NOISE_PRESETS:
            raise ValueError(f"noise.model: unknown model {name!r}; expected one of {', '.join(NOISE_PRESETS)}")
        cls = NOISE_PRESETS[name]
        allowed = {f.name for f in fields(cls)}
        for k in d:
            if k not in allowed:
                raise ValueError(f"noise.{k}: unknown parameter of {name!r}; expected one of {', '.join(sorted(allowed))}")
        return cls(**d)
    raise ValueError(f"noise must be a preset name, a dict or a NoiseModel, got {type(spec).__name__}")
