"""Range noise σ estimated from the scans themselves.

Real logs record no per-reading variance, and the detector's Eq. 10
(``s = σ_r² + C P Cᵀ``) needs one: the readers assign it from a stated
:class:`gradedge.io.VarianceModel` (default σ = 1 cm), and results on a real log
depend on that choice.  :func:`estimate_range_sigma` measures σ from the residuals of
short local fits on the smooth stretches of the scans.

Method ``"line"`` (default): a line fitted to each window of ``window`` samples
-------------------------------------------------------------------------------
A line ``{p : p·n = d}`` of the scan plane seen from the sensor has ranges
``r(θ) cos(θ − φ) = d``, so the inverse range is *exactly* linear in two parameters::

    u(θ) = 1/r(θ) = a cos θ + b sin θ,     a = cos φ / d,  b = sin φ / d.

(The same recurrence gives Eq. 1 of the paper: ``u_{i+1} = 2 cos γ u_i − u_{i−1}``.)
For every run of ``window`` consecutive valid samples centred on sample c, with
``φ_j = θ_j − θ_c`` and ``v_j = r_c / r_j`` (dimensionless), fit
``v_j = a cos φ_j + b sin φ_j`` by weighted least squares.  Range noise δr_j of std σ
gives ``δv_j = −r_c δr_j / r_j²``, i.e. ``var(v_j) = σ² r_c² / r_j⁴``; the weights
``w_j = (r_j / r_c)⁴`` are its inverse up to the common factor σ²/r_c², so the fit is
the Gauss–Markov one (weights from the measured ranges: a second-order effect).

Centre residual along the ray: ``e = r_c − r_c / v̂_c = r_c − 1/û_c`` with
``v̂_c = a`` (φ_c = 0); the normalisation by r_c cancels.  Since ``v_c = 1``, to first
order ``e = −r_c (v_c − v̂_c)``.  With X the (window, 2) design ``[cos φ_j, sin φ_j]``, W = diag(w)
and ``S = Xᵀ W X``, the weighted hat matrix is ``H = X S⁻¹ Xᵀ W`` and the residual
vector ``ε = (I − H) δv`` has covariance ``(I − H) Σ (I − H)ᵀ = Σ − X S⁻¹ Xᵀ (σ²/r_c²)``
(because ``Σ = (σ²/r_c²) W⁻¹`` and ``H Σ = X S⁻¹ Xᵀ (σ²/r_c²)`` is symmetric and
idempotent in the Σ⁻¹ metric).  At the centre (``x_c = (1, 0)``, ``w_c = 1``) this is
``(σ²/r_c²)(1 − h_c)`` with the leverage ``h_c = (S⁻¹)₀₀``; back in range units
(× r_c²)::

    var(e) = σ² (1 − h_c),        z = e / √(1 − h_c)  has std σ.

For equal ranges this is the textbook ``1 − 1/window`` (window 3: the centre minus the
mean of its neighbours, ``−Δ²r / 3`` with ``Δ²r = r_{i−1} − 2 r_i + r_{i+1}`` of std
√6 σ, so std √(2/3) σ = √(1 − 1/3) σ).  The leave-one-out residual is
``e / (1 − h_c)`` with variance ``σ² / (1 − h_c)``: scaled to unit std it is the same z,
so leave-in and leave-out give the same estimate.

Method ``"plane3"``: Eq. 1's planar prediction
----------------------------------------------
The plane through samples i−1, i predicts ``p = r_i r_{i−1} / (2 r_{i−1} cos γ − r_i)``
at i+1 (Eq. 1).  Its residual ``e = r_{i+1} − p`` has, to first order,
``var(e) = σ² (1 + (∂p/∂r_{i−1})² + (∂p/∂r_i)²)`` with ``∂p/∂r_{i−1} = −r_i² / den²``
and ``∂p/∂r_i = 2 cos γ r_{i−1}² / den²`` (``den = 2 r_{i−1} cos γ − r_i``); at
normal incidence this is the second difference's ``6 σ²``.  ``z = e / √(1 + …)``.
It uses only three samples (so fewer windows straddle an edge) but has no window
statistic to reject edges with, and near normal incidence ``p ≈ 2 r_i − r_{i−1}``
lies on the grid of a quantised log, so its residuals are grid-valued and their MAD
is biased (1 cm grid, σ = 1 cm: +12 % on simulated rooms; on fr079 11.8 mm
against 6.5 mm for ``"line"``, grid and weaker edge rejection together).  Prefer ``"line"``; ``"plane3"`` is the cross-check that
needs no fit.

Robust estimate (both methods)
------------------------------
Windows that straddle a jump, a corner, a mixed pixel or clutter give large
residuals.  Pass 1: ``σ₁ = 1.4826 · median |z|`` (the MAD, consistent for a normal
distribution; it tolerates up to half the residuals being outliers, biased upwards by
roughly 1.25 ε σ for a fraction ε of them).  Pass 2 drops the windows that do not fit
a line: for ``"line"`` the window's weighted residual sum of squares
``q = r_c² Σ w_j ε_j²`` (≈ σ² χ²_{window−2} on a line) must be below the 99.9 %
quantile of χ²_{window−2} · σ₁² (Wilson–Hilferty); for both methods ``|z| ≤ 5 σ₁``.
The estimate is the MAD of the kept z.  Pass 2 is repeated with the new σ until the
kept set no longer changes (2–4 passes on simulated rooms; about 10 on fr079, where
heavy tails from clutter and curved surfaces make each pass shrink σ noticeably and
only about half of the windows are kept).  The cuts remove about 0.1 % of the windows
of a clean line, which lowers the MAD by less than 0.1 %.  So σ is the width of the
Gaussian core of residuals on locally straight stretches; ``kept_fraction`` says how
much of the data that core is.

Range-dependent σ: ``range_bins = k`` splits the kept residuals into k bins of equal
count by the centre range, takes the MAD σ of each and fits ``σ(r) = sigma0 +
sigma_slope · r`` to them (least squares weighted by count): the model of
:class:`gradedge.io.VarianceModel`.

Range quantisation
------------------
Logs that round ranges to a step q (fr079: whole centimetres) add a rounding error
that, where the true ranges do not sit on the grid, is uniform on ±q/2: std q/√12
(1 cm → 2.9 mm), independent of the noise.  The estimator measures the total,
``√(σ² + q²/12)`` when σ ≳ q/2 (Sheppard's correction); pass ``quantum=q`` to get
``σ = √(σ_raw² − q²/12)`` in ``sigma`` (the uncorrected value stays in
``sigma_raw``).  When σ ≪ q the residuals are sums of uniform rounding errors, whose
MAD is not that of a normal distribution: noise-free readings rounded to 1 cm give
``sigma_raw`` ≈ 3.3 mm (a normal-consistent 1.4826 · MAD of the near-uniform centre
residual, not q/√12 = 2.9 mm) and a corrected σ of ≈ 1.6 mm instead of 0 (tested in
``tests/unit/gradedge/test_noise.py``).  Treat a corrected σ below q/2 as "at most about q/2".

Invalid values: a sample is used when its range is finite, > 0 and inside the
scan's ``[range_min, range_max]`` (REP 117 ``±inf`` and ``NaN`` are not); a window
needs all its samples valid and consecutive.  Variances of the scans are ignored.
Nothing here prints, reads files or draws random numbers: the same input gives the
same estimate.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from gradedge.arrays import real_array
from gradedge.scan import Scan

__all__ = ["NoiseEstimate", "estimate_range_sigma", "NOISE_METHODS", "MAD_TO_SIGMA"]

#: 1 / Φ⁻¹(3/4): the MAD of a normal distribution times this is its σ.
MAD_TO_SIGMA = 1.482602218505602
NOISE_METHODS = ("line", "plane3")
_CHI2_P = 0.999  # window-fit cut (pass 2)
_Z_CUT = 5.0  # centre-residual cut (pass 2), in units of the previous σ
_Z_P999 = 3.090232306167813  # Φ⁻¹(0.999)
_MAX_ITERATIONS = 100  # of pass 2; a few suffice on Gaussian data, ~10 on fr079


@dataclass(frozen=True)
class NoiseEstimate:
    """The range noise measured from scans.

    Attributes
    ----------
    sigma : float
        Estimated range noise σ (m), after the quantisation correction when
        ``quantum`` was given (else equal to ``sigma_raw``).
    sigma_raw : float
        1.4826 · MAD of the kept scaled residuals (m), no correction.
    residuals : int
        Number of scaled residuals the final estimate uses.
    windows : int
        Number of candidate windows (all samples valid) before edge rejection.
    scans : int
        Number of scans used.
    method : str
        ``"line"`` or ``"plane3"``.
    window : int
        Samples per fit (3 for ``"plane3"``).
    quantum : float or None
        Range quantisation step (m) corrected for, or None.
    sigma0, sigma_slope : float or None
        ``σ(r) = sigma0 + sigma_slope · r`` (m, m per m) fitted over range bins when
        ``range_bins`` was given, else None.
    bins : tuple of (r_lo, r_hi, r_median, sigma, count), or ()
        Per range bin (m, m, m, m, int); sigma corrected like ``sigma``.
    iterations : int
        Passes of the edge rejection until the kept set stopped changing.
    """

    sigma: float
    sigma_raw: float
    residuals: int
    windows: int
    scans: int
    method: str
    window: int
    quantum: float | None = None
    sigma0: float | None = None
    sigma_slope: float | None = None
    bins: tuple = ()
    iterations: int = 0

    @property
    def kept_fraction(self) -> float:
        """Share of the candidate windows that the edge rejection kept."""
        return self.residuals / self.windows if self.windows else 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (for ``metrics.json``): every field, bins as a list of dicts."""
        d = asdict(self)
        d["sigma_m"] = d.pop("sigma")
        d["sigma_raw_m"] = d.pop("sigma_raw")
        d["quantum_m"] = d.pop("quantum")
        d["sigma0_m"] = d.pop("sigma0")
        d["kept_fraction"] = self.kept_fraction
        d["bins"] = [{"r_lo_m": b[0], "r_hi_m": b[1], "r_median_m": b[2], "sigma_m": b[3], "count": b[4]}
                     for b in self.bins]
        d["description"] = (f"range sigma from residuals of {self.window}-sample {self.method} fits, "
                            f"1.4826*MAD after edge rejection")
        return d

    def variance_model(self, linear: bool = False):
        """A :class:`gradedge.io.VarianceModel` with this σ (constant), or with the
        binned ``sigma0 + sigma_slope·r`` when ``linear`` (negative parts clipped to 0;
        needs ``range_bins``)."""
        from gradedge.io.variance import VarianceModel

        if not linear:
            return VarianceModel.constant(self.sigma)
        if self.sigma0 is None:
            raise ValueError("a linear variance model needs an estimate made with range_bins")
        slope = max(self.sigma_slope, 0.0)
        sigma0 = max(self.sigma0, 0.0)
        if sigma0 == 0.0 and slope == 0.0:
            return VarianceModel.constant(self.sigma)
        return VarianceModel.linear(sigma0, slope)


# ---------------------------------------------------------------------------- inputs
def _check_int(name, value, lo, hi=None):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo or (hi is not None and value > hi):
        bound = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ValueError(f"{name} must be an integer {bound}, got {value!r}")
    return int(value)


def _spread(n: int, k: int) -> np.ndarray:
    """k indices spread evenly over range(n) (all of them when k >= n)."""
    if k >= n:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, k)).astype(np.int64))


def _rows_from_array(arr, angle_increment, range_min, range_max, max_scans):
    if angle_increment is None:
        raise ValueError("a 2-D array of ranges needs angle_increment (rad)")
    gamma = float(angle_increment)
    if not (math.isfinite(gamma) and 0.0 < gamma < math.pi / 6):
        raise ValueError(f"angle_increment must be in (0, π/6) rad, got {angle_increment!r}")
    if arr.ndim != 2:
        raise ValueError(f"ranges must be a 2-D array (scans, samples), got shape {arr.shape}")
    bearings = gamma * np.arange(arr.shape[1], dtype=np.float64)
    for i in _spread(arr.shape[0], max_scans):
        yield arr[i], bearings, gamma, range_min, range_max


def _rows_from_scans(scans, max_scans):
    if isinstance(scans, Sequence) or (hasattr(scans, "__len__") and hasattr(scans, "__getitem__")):
        # a list, tuple or ScanLog: spread over the whole log
        items = (scans[int(i)] for i in _spread(len(scans), max_scans))
    else:
        items = itertools.islice(scans, max_scans)  # a stream: the first max_scans, no more read
    for scan in items:
        if not isinstance(scan, Scan):
            raise TypeError(f"expected gradedge.Scan items, got {type(scan).__name__}")
        yield scan.ranges, scan.bearings, scan.angle_increment, scan.range_min, scan.range_max


def _concatenate(rows):
    """Ranges with NaN between scans (windows never cross one) and their bearings."""
    ranges, bearings, gammas, n_scans = [], [], [], 0
    gap = np.full(1, np.nan)
    for r, b, gamma, lo, hi in rows:
        r = np.asarray(r, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(r) & (r > 0.0) & (r >= lo) & (r <= hi)
        ranges += [np.where(ok, r, np.nan), gap]
        bearings += [np.asarray(b, dtype=np.float64), gap]
        gammas.append(np.full(r.shape[0] + 1, float(gamma)))
        n_scans += 1
    if n_scans == 0:
        return np.empty(0), np.empty(0), np.empty(0), 0
    return np.concatenate(ranges), np.concatenate(bearings), np.concatenate(gammas), n_scans


# ---------------------------------------------------------------------------- residuals
def _line_residuals(r, theta, window):
    """Scaled centre residuals z (m, std σ), window statistic q (m²) and centre range.

    r, theta : (n,) float with NaN at invalid samples.  Returns three (m,) arrays,
    one entry per window whose samples are all valid and whose fit is regular.
    """
    if r.size < window:
        return np.empty(0), np.empty(0), np.empty(0)
    R = np.lib.stride_tricks.sliding_window_view(r, window)
    T = np.lib.stride_tricks.sliding_window_view(theta, window)
    keep = np.all(np.isfinite(R), axis=1) & np.all(np.isfinite(T), axis=1)
    R, T = R[keep], T[keep]
    c = window // 2
    rc = R[:, c:c + 1]
    phi = T - T[:, c:c + 1]
    x0, x1 = np.cos(phi), np.sin(phi)
    v = rc / R  # v_j = r_c / r_j
    w = (R / rc) ** 4  # inverse variance of v_j up to σ²/r_c²
    # S = Xᵀ W X (2×2) and t = Xᵀ W v, per window.
    s00, s01, s11 = (w * x0 * x0).sum(1), (w * x0 * x1).sum(1), (w * x1 * x1).sum(1)
    t0, t1 = (w * x0 * v).sum(1), (w * x1 * v).sum(1)
    det = s00 * s11 - s01 * s01
    with np.errstate(divide="ignore", invalid="ignore"):
        a = (s11 * t0 - s01 * t1) / det  # β = S⁻¹ t
        b = (s00 * t1 - s01 * t0) / det
        h = s11 / det  # leverage of the centre: (S⁻¹)₀₀ with x_c = (1, 0), w_c = 1
        eps = v - (a[:, None] * x0 + b[:, None] * x1)
        q = rc[:, 0] ** 2 * (w * eps * eps).sum(1)  # ≈ σ² χ²_{window−2}
        e = rc[:, 0] - rc[:, 0] / a  # centre residual along the ray (m)
        z = e / np.sqrt(1.0 - h)  # var(e) = σ² (1 − h_c): z has std σ
    ok = (det > 0.0) & (a > 0.0) & (h < 1.0) & np.isfinite(z) & np.isfinite(q)
    return z[ok], q[ok], rc[ok, 0]


def _plane3_residuals(r, gamma):
    """Scaled Eq. 1 prediction residuals z (m, std σ) and the predicted sample's range."""
    if r.size < 3:
        return np.empty(0), np.empty(0)
    r0, r1, r2 = r[:-2], r[1:-1], r[2:]
    c1 = np.cos(gamma[1:-1])
    with np.errstate(divide="ignore", invalid="ignore"):
        den = 2.0 * r0 * c1 - r1
        p = r0 * r1 / den  # Eq. 1
        dp0 = -r1 * r1 / den**2  # ∂p/∂r_{i−1}
        dp1 = 2.0 * c1 * r0 * r0 / den**2  # ∂p/∂r_i
        z = (r2 - p) / np.sqrt(1.0 + dp0 * dp0 + dp1 * dp1)  # var(r2 − p) = σ² (1 + dp0² + dp1²)
    ok = np.isfinite(z) & (p > 0.0) & (den > 0.0)
    return z[ok], r2[ok]


def _chi2_quantile(df: int) -> float:
    """Wilson–Hilferty approximation of the 99.9 % quantile of χ²_df (+1.7 % at df 3, +1.2 % at df 5, under 1 % from df 7)."""
    k = float(df)
    return k * (1.0 - 2.0 / (9.0 * k) + _Z_P999 * math.sqrt(2.0 / (9.0 * k))) ** 3


def _mad_sigma(z: np.ndarray) -> float:
    return MAD_TO_SIGMA * float(np.median(np.abs(z)))


def _corrected(sigma_raw: float, quantum: float | None) -> float:
    if quantum is None:
        return sigma_raw
    return math.sqrt(max(sigma_raw * sigma_raw - quantum * quantum / 12.0, 0.0))  # Sheppard


# ---------------------------------------------------------------------------- public
def estimate_range_sigma(scans_or_ranges, angle_increment: float | None = None, *, method: str = "line",
                         window: int = 7, max_scans: int = 200, min_residuals: int = 200,
                         quantum: float | None = None, range_bins: int | None = None,
                         range_min: float = 0.0, range_max: float = math.inf) -> NoiseEstimate:
    """Estimate the range noise σ (m) from residuals of short local fits.

    Parameters
    ----------
    scans_or_ranges : Scan, iterable of Scan, or (m, n) float array
        Scans as the readers and the simulator produce them (a list or a
        :class:`gradedge.io.ScanLog` is sampled, a stream is read from the start), or
        ranges (m) of m scans of n samples with bearings ``angle_increment · j``.
        REP 117 values (``±inf``, ``NaN``) and ranges outside the limits are skipped.
    angle_increment : float, optional
        γ (rad), required for an array and ignored for scans (each has its own).
    method : {"line", "plane3"}
        ``"line"``: weighted line fit to each window of ``window`` samples, centre
        residual (see the module docstring).  ``"plane3"``: Eq. 1's prediction of
        each sample from the two before it.
    window : int
        Samples per line fit, odd, 5–15 sensible (3 allowed); ignored for "plane3".
    max_scans : int
        Use at most this many scans: spread evenly over a sequence (list, ScanLog,
        array rows), the first ones of a stream.
    min_residuals : int
        Fewer kept residuals than this raise ``ValueError``.
    quantum : float, optional
        Range quantisation step (m) to correct for (fr079: 0.01); see the module
        docstring.  None: no correction.
    range_bins : int, optional
        Also fit ``σ(r) = sigma0 + sigma_slope · r`` over this many equal-count bins
        of the centre range (≥ 2; each needs ``min_residuals // range_bins`` residuals).
    range_min, range_max : float
        Limits (m) for an array input; scans use their own.

    Returns
    -------
    NoiseEstimate

    Raises
    ------
    ValueError
        Bad parameters, or too few residuals (the message says how many were found
        and how many are needed).
    TypeError
        Items of the iterable that are not :class:`gradedge.Scan`.
    """
    if method not in NOISE_METHODS:
        raise ValueError(f"method must be one of {NOISE_METHODS}, got {method!r}")
    max_scans = _check_int("max_scans", max_scans, 1)
    min_residuals = _check_int("min_residuals", min_residuals, 1)
    if method == "line":
        window = _check_int("window", window, 3, 101)
        if window % 2 == 0:
            raise ValueError(f"window must be odd (a centre sample), got {window}")
    else:
        window = 3
    if quantum is not None:
        quantum = float(quantum)
        if not (math.isfinite(quantum) and quantum > 0.0):
            raise ValueError(f"quantum must be a finite step > 0 m, got {quantum!r}")
    if range_bins is not None:
        range_bins = _check_int("range_bins", range_bins, 2, 1000)
    range_min, range_max = float(range_min), float(range_max)
    if not (range_min >= 0.0 and range_min < range_max):
        raise ValueError(f"need 0 <= range_min < range_max, got {range_min!r}, {range_max!r}")

    if isinstance(scans_or_ranges, Scan):
        rows = _rows_from_scans([scans_or_ranges], max_scans)
    elif isinstance(scans_or_ranges, np.ndarray):
        rows = _rows_from_array(real_array("ranges", scans_or_ranges), angle_increment,
                                range_min, range_max, max_scans)
    elif isinstance(scans_or_ranges, Iterable):
        rows = _rows_from_scans(scans_or_ranges, max_scans)
    else:
        raise TypeError(f"expected a Scan, an iterable of Scans or a 2-D array, got {type(scans_or_ranges).__name__}")
    r, theta, gamma, n_scans = _concatenate(rows)

    if method == "line":
        z, q, rc = _line_residuals(r, theta, window)
        q_cut = _chi2_quantile(window - 2)
    else:
        z, rc = _plane3_residuals(r, gamma)
        q, q_cut = None, None
    windows = int(z.size)

    def too_few(found: int, stage: str):
        return ValueError(
            f"too little data to estimate the range noise: {found} residuals {stage} "
            f"from {n_scans} scans ({windows} windows of {window} consecutive valid samples), "
            f"need at least {min_residuals}")

    if windows < min_residuals:
        raise too_few(windows, "found")
    # Pass 1: the MAD of every residual.  Pass 2, repeated to a fixed point: drop the
    # windows that do not fit a line at the current σ, then the MAD of the rest.
    sigma = _mad_sigma(z)
    keep = np.ones(windows, dtype=bool)
    iterations = 0
    while sigma > 0.0 and iterations < _MAX_ITERATIONS:
        new = np.abs(z) <= _Z_CUT * sigma
        if q is not None:
            new &= q <= q_cut * sigma * sigma
        if new.sum() < min_residuals:
            raise too_few(int(new.sum()), "left after edge rejection")
        iterations += 1
        if np.array_equal(new, keep):
            break
        keep = new
        sigma = _mad_sigma(z[keep])
    z_kept, r_kept = z[keep], rc[keep]

    sigma0 = slope = None
    bins: tuple = ()
    if range_bins is not None:
        per_bin = max(min_residuals // range_bins, 1)
        if z_kept.size < per_bin * range_bins:
            raise too_few(int(z_kept.size), f"for {range_bins} range bins")
        order = np.argsort(r_kept, kind="stable")
        rows_b = []
        for part in np.array_split(order, range_bins):
            rb = r_kept[part]
            rows_b.append((float(rb.min()), float(rb.max()), float(np.median(rb)),
                           _corrected(_mad_sigma(z_kept[part]), quantum), int(part.size)))
        bins = tuple(rows_b)
        rm = np.array([b[2] for b in bins])
        sb = np.array([b[3] for b in bins])
        wb = np.array([b[4] for b in bins], dtype=np.float64)
        # Weighted least squares for σ_b = sigma0 + slope · r_b (weights: counts).
        A = np.column_stack([np.ones_like(rm), rm]) * np.sqrt(wb)[:, None]
        if np.ptp(rm) > 0.0:
            coef = np.linalg.lstsq(A, sb * np.sqrt(wb), rcond=None)[0]
            sigma0, slope = float(coef[0]), float(coef[1])
        else:
            sigma0, slope = float(np.average(sb, weights=wb)), 0.0

    corrected = _corrected(sigma, quantum)
    if corrected == 0.0 and sigma > 0.0:  # 0 is no noise model: say why instead of returning it
        raise ValueError(f"the ranges vary less ({sigma:.3g} m) than rounding to quantum={quantum:g} m alone "
                         f"would make them (q/√12 = {quantum / math.sqrt(12.0):.3g} m): are they rounded to "
                         f"{quantum:g} m? Estimate without quantum, or with the step they are rounded to")
    return NoiseEstimate(sigma=corrected, sigma_raw=sigma, residuals=int(z_kept.size),
                         windows=windows, scans=n_scans, method=method, window=window, quantum=quantum,
                         sigma0=sigma0, sigma_slope=slope, bins=bins, iterations=iterations)
