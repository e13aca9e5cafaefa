"""Range variance model for real sensors, which record no per-reading variance.

The detector's Eq. 10 (``s = σ_r² + C P Cᵀ``) needs the range variance σ_r² of every
sample.  Simulated scans carry it; real logs and bags do not, so a reader assigns it
from a stated model:

    σ(r) = sigma0 + sigma_slope · r          (m),   σ_r² = σ(r)²   (m²)

``sigma_slope = 0`` is a constant σ; ``sigma_slope > 0`` lets σ grow with range (time
of flight scanners whose spot grows and whose return weakens with range).

Default (:data:`DEFAULT_VARIANCE`): constant σ = 1 cm, for a SICK-like 2D scanner.
That is the range resolution fr079 records (readings in whole centimetres; the
quantisation alone is 1 cm/√12 ≈ 3 mm) and the order of the errors SICK states for
its LMS 2xx scanners (millimetres to a few centimetres, by mode and range).  It is
not a calibration: on fr079 the planar 3-point prediction misses the next reading by
a median of 2 cm, which σ ≈ 1 cm per reading does not contradict.  Change it for another sensor; every scan a reader returns
states the model it used in ``scan.meta["variance_model"]`` (:meth:`VarianceModel.to_dict`).

Invalid readings (REP 117 ``±inf``, ``NaN``) get a ``NaN`` variance.

A model a user states (:meth:`VarianceModel.parse`, ``--range-sigma``, a config's
``range_sigma``) must also be *sensible* (:meth:`VarianceModel.check_sensible`):
``sigma0`` 0 or in :data:`SIGMA0_RANGE` = [1 µm, 10 m], ``sigma_slope`` 0 or in
:data:`SLOPE_RANGE` = [1e-6, 1] m per m.  Outside them the run is meaningless or
silently empty: σ below 1e-154 m squares to a variance of 0 and σ above 1e154 m to
``inf``, and either makes every sample invalid (the detector then runs, finds
nothing and exits 0); below 1 µm — a thousandth of the finest ladar resolution,
fr079 records whole centimetres — every reading's rounding breaks the gate; above
10 m the gate (4σ = 40 m) swallows every jump a scanner of at most 80 m meets; a
slope above 1 makes σ larger than the range it belongs to.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["VarianceModel", "DEFAULT_VARIANCE", "SIGMA0_RANGE", "SLOPE_RANGE"]

#: Sensible ``sigma0`` when not 0 (m), see the module docstring.
SIGMA0_RANGE = (1e-6, 10.0)
#: Sensible ``sigma_slope`` when not 0 (m per m of range).
SLOPE_RANGE = (1e-6, 1.0)

_NUMBER = r"[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?"
_PARSE = re.compile(rf"^\s*({_NUMBER})\s*(?:\+\s*({_NUMBER})\s*\*?\s*r\s*)?$")


@dataclass(frozen=True)
class VarianceModel:
    """σ(r) = ``sigma0`` + ``sigma_slope`` · r, variance σ².

    Attributes
    ----------
    sigma0 : float
        Standard deviation at zero range (m), ≥ 0.
    sigma_slope : float
        Growth of σ with range (m per m of range), ≥ 0.  0 means constant σ.
    """

    sigma0: float = 0.01
    sigma_slope: float = 0.0

    def __post_init__(self) -> None:
        for name in ("sigma0", "sigma_slope"):
            value = getattr(self, name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a number, got {value!r}") from None
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
            object.__setattr__(self, name, value)
        if self.sigma0 == 0.0 and self.sigma_slope == 0.0:
            raise ValueError("sigma0 and sigma_slope cannot both be 0: every variance would be 0")

    @classmethod
    def constant(cls, sigma: float) -> VarianceModel:
        """The same σ (m) at every range."""
        return cls(sigma0=sigma, sigma_slope=0.0)

    @classmethod
    def linear(cls, sigma0: float, sigma_slope: float) -> VarianceModel:
        """σ = ``sigma0`` + ``sigma_slope`` · r (m, m per m)."""
        return cls(sigma0=sigma0, sigma_slope=sigma_slope)

    @classmethod
    def parse(cls, text: str) -> VarianceModel:
        """Read ``"0.01"`` (constant σ in m) or ``"0.01+0.002r"`` (σ = a + b·r).

        Meant for command-line options; raises ValueError naming the expected form,
        or the bound broken (:meth:`check_sensible`).
        """
        match = _PARSE.match(str(text))
        if match is None:
            raise ValueError(f"bad variance model {str(text)[:80]!r}: expected 'SIGMA' or 'SIGMA0+SLOPE*r' (metres)")
        return cls(float(match.group(1)), float(match.group(2) or 0.0)).check_sensible()

    def check_sensible(self) -> "VarianceModel":
        """This model, if a user may state it (module docstring); else ValueError
        naming the parameter, the bounds and why."""
        for name, value, (lo, hi), unit in (("sigma0", self.sigma0, SIGMA0_RANGE, "m"),
                                            ("sigma_slope", self.sigma_slope, SLOPE_RANGE, "m per m")):
            if value != 0.0 and not (lo <= value <= hi):
                why = ("finer than any range sensor resolves (and squares to a variance of 0 below 1e-154 m: "
                       "every sample invalid)" if value < lo else
                       "so wide that every gate accepts every jump (and squares to inf above 1e154 m: every sample "
                       "invalid)" if name == "sigma0" else "sigma would exceed the range itself")
                raise ValueError(f"{name} = {value!r} {unit} is outside the sensible range 0 or [{lo:g}, {hi:g}] "
                                 f"{unit}: {why}")
        return self

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> VarianceModel:
        """Inverse of :meth:`to_dict` (extra keys such as ``description`` are ignored)."""
        try:
            return cls(sigma0=data["sigma0_m"], sigma_slope=data.get("sigma_slope", 0.0))
        except (KeyError, TypeError, AttributeError):
            raise ValueError(f"bad variance model dict {data!r}: needs 'sigma0_m' (and 'sigma_slope')") from None

    @property
    def kind(self) -> str:
        """``"constant"`` or ``"linear"``."""
        return "constant" if self.sigma_slope == 0.0 else "linear"

    def describe(self) -> str:
        """One line stating the model, e.g. ``sigma = 0.01 m + 0.002 * r (range variance sigma^2)``."""
        if self.kind == "constant":
            return f"sigma = {self.sigma0:g} m at every range (range variance sigma^2)"
        return f"sigma = {self.sigma0:g} m + {self.sigma_slope:g} * r (range variance sigma^2)"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description: kind, parameters and the formula in words."""
        return {
            "kind": self.kind,
            "sigma0_m": self.sigma0,
            "sigma_slope": self.sigma_slope,
            "description": self.describe(),
        }

    def sigma(self, ranges: np.ndarray) -> np.ndarray:
        """(n,) float: σ (m) of each range; ``NaN`` where the range is not finite."""
        r = np.asarray(ranges, dtype=np.float64)
        if r.ndim != 1:
            raise ValueError(f"ranges must be a 1-D array, got shape {r.shape}")
        finite = np.isfinite(r)
        out = np.full(r.shape, np.nan)
        out[finite] = self.sigma0 + self.sigma_slope * np.abs(r[finite])
        return out

    def variances(self, ranges: np.ndarray) -> np.ndarray:
        """(n,) float: σ_r² (m²) of each range; ``NaN`` where the range is not finite."""
        return self.sigma(ranges) ** 2


#: σ = 1 cm at every range: a SICK-like 2D scanner (see the module docstring).
DEFAULT_VARIANCE = VarianceModel(sigma0=0.01, sigma_slope=0.0)
