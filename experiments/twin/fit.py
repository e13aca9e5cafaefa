"""The twin's sensor models, fitted on the build half: range noise σ(r) with tails, dropouts, the cast.

* :func:`cast` — the map's range, incidence and hit point of every beam of a half, by
  :class:`gradedge.sim.World` (PyBullet or Embree) on the twin's scene.
* :func:`beam_context` — per beam, what the models and the breakdowns read: distance in
  beams to the nearest range jump, incidence, plane beams.
* :class:`NoiseFit` — σ(r) = σ₀ + s·r fitted to the robust spread (1.4826 MAD) of the
  residuals r_real − r_map on plane beams, per range bin (weighted least squares); the
  tail as a second Gaussian carrying the excess beyond 3σ; the log's range quantum
  removed in quadrature (the twin rounds its ranges to the same quantum, which adds it back).
* :func:`fit_mixed` — how often a beam beside a jump of the map returns a range between
  the jump's sides (a mixed return); the twin draws them at that rate.
* :class:`DropoutModel` — the probability of no return of a beam the map says hits:
  the no-return rate of its surface patch (``patch`` m squares of the hit point),
  shrunk toward the rate of its (range, incidence, near-a-jump) bin; of a beam the map
  says misses: the rate of real no-returns among such beams.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Cast", "cast", "jump_distance", "beam_context", "SigmaLine", "robust_sigma", "fit_sigma_line", "NoiseFit", "fit_noise", "DropoutModel", "fit_dropout",
           "RANGE_BINS", "INCIDENCE_BINS_DEG", "EDGE_BINS", "JUMP_M", "simulate", "jump_sides", "fit_mixed",
           "MIXED_MARGIN_M"]

#: Range bins (m), incidence bins (deg) and distance-to-jump bins (beams) of the fits and breakdowns.
RANGE_BINS = (0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 25.0, 50.0)
INCIDENCE_BINS_DEG = (0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0)
EDGE_BINS = (0, 1, 2, 3, 6, 11, 10**6)
#: A range jump: neighbours differing by more than this (m), or a return beside no return.
JUMP_M = 0.3
#: A plane beam (the noise fit): at least this many beams from a jump of either scan,
#: incidence below this (deg), residual within this (m: not a dynamic object).
PLANE_EDGE_BEAMS = 3
PLANE_MAX_INCIDENCE_DEG = 70.0
PLANE_MAX_RESIDUAL_M = 0.2


@dataclass(frozen=True, eq=False)
class Cast:
    """The map seen from a half's poses: (N, n) arrays."""

    ranges: np.ndarray     # m; +inf where the map has nothing within range_max
    incidence: np.ndarray  # rad from the surface normal; NaN on a miss
    points: np.ndarray     # (N, n, 2) world hit points (m); NaN on a miss


def cast(world, scans, height: float) -> Cast:
    """Every beam of ``scans`` (a LogScans) cast into ``world`` from its laser at ``height`` (m)."""
    N, n = scans.ranges.shape
    a = scans.world_angles().reshape(-1)
    dirs = np.column_stack([np.cos(a), np.sin(a), np.zeros(a.size)])
    orig = np.column_stack([np.repeat(scans.origins, n, axis=0), np.full(a.size, height)])
    hits = world.cast(orig, dirs, scans.range_max, normals=True)
    r = hits.distance.reshape(N, n)
    with np.errstate(invalid="ignore"):
        cos_i = np.abs(np.sum(hits.normal[:, :2] * dirs[:, :2], axis=1)
                       / np.maximum(np.linalg.norm(hits.normal[:, :2], axis=1), 1e-12))
    inc = np.where(np.isfinite(r.reshape(-1)), np.arccos(np.clip(cos_i, 0.0, 1.0)), np.nan).reshape(N, n)
    pts = scans.points(np.where(np.isfinite(r), r, np.nan))
    return Cast(r, inc, pts)


def jump_distance(ranges: np.ndarray, jump: float = JUMP_M) -> np.ndarray:
    """(N, n) int: beams from each beam to the nearest range jump of its scan (a jump lies
    between beams i and i+1; both count as at distance 0); 10**6 in a scan without one."""
    N, n = ranges.shape
    r = np.where(np.isfinite(ranges), ranges, np.inf)
    with np.errstate(invalid="ignore"):
        j = (np.abs(np.diff(r, axis=1)) > jump) | (np.isfinite(r[:, 1:]) != np.isfinite(r[:, :-1]))
    out = np.full((N, n), 10**6, dtype=np.int64)
    idx = np.arange(n)
    for k in range(N):
        e = np.flatnonzero(j[k])
        if not e.size:
            continue
        marks = np.unique(np.concatenate([e, e + 1]))
        pos = np.searchsorted(marks, idx)
        left = marks[np.clip(pos - 1, 0, marks.size - 1)]
        right = marks[np.clip(pos, 0, marks.size - 1)]
        out[k] = np.minimum(np.abs(idx - left), np.abs(idx - right))
    return out


def beam_context(real: np.ndarray, twin: Cast) -> dict:
    """Per beam of a half ((N, n) each): ``edge_real`` / ``edge_map`` (beams to the nearest
    jump of the real scan / of the map's), ``both`` (both return), ``residual`` (r_real − r_map, m;
    NaN unless both), ``plane`` (the noise fit's beams, module constants)."""
    both = np.isfinite(real) & np.isfinite(twin.ranges)
    res = np.where(both, real - np.where(both, twin.ranges, 0.0), np.nan)
    edge_real, edge_map = jump_distance(real), jump_distance(twin.ranges)
    with np.errstate(invalid="ignore"):
        plane = (both & (edge_real >= PLANE_EDGE_BEAMS) & (edge_map >= PLANE_EDGE_BEAMS)
                 & (np.degrees(twin.incidence) < PLANE_MAX_INCIDENCE_DEG) & (np.abs(res) < PLANE_MAX_RESIDUAL_M))
    return {"both": both, "residual": res, "edge_real": edge_real, "edge_map": edge_map, "plane": plane}


@dataclass(frozen=True)
class SigmaLine:
    """σ(r) = sigma0 + slope·r (m) fitted to per-range-bin spreads."""

    sigma0: float
    slope: float
    bins: tuple              # per range bin: (lo, hi, n, sigma_m, bias_m)
    fit_residual: float      # RMS of (σ_bin − σ(r_bin)) / σ_bin over the fitted bins, weighted by counts
    samples: int

    def __call__(self, r) -> np.ndarray:
        return self.sigma0 + self.slope * np.asarray(r, dtype=np.float64)

    def to_dict(self) -> dict:
        return {"sigma0_m": self.sigma0, "slope_m_per_m": self.slope, "fit_residual_rel_rms": self.fit_residual,
                "samples": self.samples,
                "by_range": [{"range_m": [lo, hi], "n": n, "sigma_m": s, "bias_m": b} for lo, hi, n, s, b in self.bins]}


#: σ of a Gaussian clipped at ±3σ relative to its σ: sqrt(1 - 6 φ(3) / (2 Φ(3) - 1)).
_CLIP3 = 0.98657


def robust_sigma(e: np.ndarray, iterations: int = 5) -> tuple[float, float]:
    """(σ, centre) of ``e`` ((m,) m) without its outliers: from 1.4826 MAD (the RMS when
    MAD is 0), the RMS of the values within 3σ of their mean, corrected for the clip,
    iterated.  Unlike MAD alone it varies smoothly on quantised values (fr079 and the
    tests write ranges to the cm: MAD of cm steps is a whole number of cm)."""
    c = float(np.median(e))
    s = float(1.4826 * np.median(np.abs(e - c)))
    if s == 0.0:
        s = float(np.sqrt(np.mean((e - c) ** 2)))
    for _ in range(iterations):
        if s == 0.0:
            break
        kept = e[np.abs(e - c) < 3.0 * s]
        if kept.size < 10:
            break
        c = float(kept.mean())
        s = float(kept.std()) / _CLIP3
    return s, c


def fit_sigma_line(r: np.ndarray, e: np.ndarray, scale: float = 1.0) -> SigmaLine:
    """Fit σ(r) to values ``e`` ((m,) m) at ranges ``r``: per range bin of at least 30 values
    ``scale`` times their :func:`robust_sigma`, then weighted least squares of a line
    (weights √count), or a constant when the line would not keep σ positive or the bins
    span under 0.5 m."""
    bins, x, y, w = [], [], [], []
    for lo, hi in zip(RANGE_BINS[:-1], RANGE_BINS[1:]):
        m = (r >= lo) & (r < hi)
        if m.sum() < 30:
            continue
        s, med = robust_sigma(e[m])
        s *= scale
        bins.append((lo, hi, int(m.sum()), s, med))
        x.append(float(np.median(r[m])))
        y.append(s)
        w.append(float(m.sum()))
    if not bins:
        raise ValueError(f"{e.size} values: no range bin holds 30, too few to fit the range noise")
    x, y, w = np.array(x), np.array(y), np.sqrt(np.array(w))
    s0, s1 = float(np.average(y, weights=w ** 2)), 0.0
    if len(x) >= 2 and np.ptp(x) > 0.5:
        A = np.column_stack([np.ones_like(x), x]) * w[:, None]
        (a0, a1), *_ = np.linalg.lstsq(A, y * w, rcond=None)
        if a0 > 0 and a1 >= 0:
            s0, s1 = float(a0), float(a1)
    rel = float(np.sqrt(np.average(((y - (s0 + s1 * x)) / y) ** 2, weights=w ** 2)))
    return SigmaLine(s0, s1, tuple(bins), rel, int(e.size))


@dataclass(frozen=True)
class NoiseFit:
    """The range noise: ``residual`` the spread of r_real − r_map (sensor, poses and map
    together), ``sensor`` the spread of the scans' own second differences, with no map
    range in it (what the sensor repeats) — though on the beams the map finds planar, so
    it moves a little with the map's resolution and backend; the twin draws ``sensor`` (its geometry already carries
    the map's error) with a Gaussian tail carrying the residuals' excess beyond 3σ."""

    residual: SigmaLine
    sensor: SigmaLine
    quantum: float
    tail_fraction: float
    tail_sigma: float

    @property
    def sigma0(self) -> float:
        return self.sensor.sigma0

    @property
    def slope(self) -> float:
        return self.sensor.slope

    def sigma(self, r) -> np.ndarray:
        """σ of the sensor at range ``r`` (m), the log's quantum included."""
        return self.sensor(r)

    def sensor_sigma(self, r) -> np.ndarray:
        """σ the twin draws at range ``r`` (m): :meth:`sigma` with the quantum removed in quadrature."""
        s = self.sigma(r)
        return np.sqrt(np.maximum(s * s - self.quantum ** 2 / 12.0, (0.25 * s) ** 2))

    def to_dict(self) -> dict:
        return {"model": "sigma(r) = sigma0 + slope * r of the sensor (no map range in it: robust sigma of the scans' "
                         "second differences / sqrt 6 on the beams the map finds planar, by range bin); the twin "
                         "draws it with the range "
                         "quantum removed in quadrature, plus a Gaussian tail",
                "sigma0_m": self.sensor.sigma0, "slope_m_per_m": self.sensor.slope,
                "fit_residual_rel_rms": self.sensor.fit_residual, "range_quantum_m": self.quantum,
                "tail_fraction": self.tail_fraction, "tail_sigma_m": self.tail_sigma,
                "sensor": self.sensor.to_dict(),
                "against_map": {"model": "robust sigma of r_real - r_map on plane beams by range bin (sensor, pose "
                                         "and map errors together)", **self.residual.to_dict()}}


def fit_noise(real: np.ndarray, twin: Cast, ctx: dict, quantum: float) -> NoiseFit:
    """Fit :class:`NoiseFit` on a half's plane beams (module docstring)."""
    plane = ctx["plane"]
    e = ctx["residual"][plane]
    r = twin.ranges[plane]
    if e.size < 50:
        raise ValueError(f"{e.size} plane beams where the scans and the map agree: too few to fit the range noise")
    residual = fit_sigma_line(r, e)
    # second differences r[i-1] - 2 r[i] + r[i+1] of three plane beams: variance 6 σ² (the
    # wall's own curvature in range, r·γ² at most, is far below σ at the log's increments)
    p3 = plane[:, :-2] & plane[:, 1:-1] & plane[:, 2:]
    with np.errstate(invalid="ignore"):  # inf - inf off the plane beams, dropped by p3
        d2 = (real[:, :-2] - 2.0 * real[:, 1:-1] + real[:, 2:])[p3]
    sensor = fit_sigma_line(twin.ranges[:, 1:-1][p3], d2, scale=1.0 / math.sqrt(6.0))
    # the tail, with no map range in it either: second differences beyond 3σ (√6 σ each) above what a
    # Gaussian puts there.  Against the map the tail is 2.5 times heavier on fr079, but
    # that is the poses' error, smooth along a scan, which the twin's geometry carries
    # already; drawn beam by beam it made the twin's scans rougher than the real ones.
    # One outlying beam e puts three second differences out (2e at it, e beside it: RMS
    # e·√2), so a third of the excess share of them is the share of outlying beams.
    sd = math.sqrt(6.0) * sensor(twin.ranges[:, 1:-1][p3])
    beyond = np.abs(d2) > 3.0 * sd
    tail_fraction = max(0.0, float(beyond.mean()) - 0.0027) / 3.0
    tail_sigma = float(np.sqrt(np.mean(d2[beyond] ** 2) / 2.0)) if beyond.any() else 0.0
    return NoiseFit(residual, sensor, float(quantum), tail_fraction, tail_sigma)


@dataclass(frozen=True, eq=False)
class DropoutModel:
    """P(no return) of a beam; see module docstring.  ``table``: (range, incidence, near) bin rates."""

    patch: float
    patch_rates: dict        # (i, j) patch -> (no-returns, beams)
    table: np.ndarray        # (range bins, incidence bins, 2) smoothed rate
    table_counts: np.ndarray  # same shape: beams
    miss_rate: float         # P(no return | the map has nothing there)
    overall: float
    shrink: float = 5.0

    def probability(self, twin: Cast, edge_map: np.ndarray) -> np.ndarray:
        """(N, n) float: P(no return) of every beam of a half cast into the map."""
        hit = np.isfinite(twin.ranges)
        p = np.full(twin.ranges.shape, self.miss_rate)
        ri, ii, near = _bins(twin.ranges[hit], twin.incidence[hit], edge_map[hit])
        base = self.table[ri, ii, near]
        keys = np.floor(twin.points[hit] / self.patch).astype(np.int64)
        drops = np.zeros(base.size)
        seen = np.zeros(base.size)
        for t, (a, b) in enumerate(map(tuple, keys)):
            d, n = self.patch_rates.get((a, b), (0, 0))
            drops[t], seen[t] = d, n
        p[hit] = (drops + self.shrink * base) / (seen + self.shrink)
        return p

    def to_dict(self) -> dict:
        return {"model": "per surface patch no-return rate, shrunk toward its (range, incidence, near a jump) bin; "
                         "map misses at their own rate",
                "patch_m": self.patch, "patches": len(self.patch_rates), "shrink_beams": self.shrink,
                "miss_rate": self.miss_rate, "overall_rate": self.overall,
                "range_bins_m": list(RANGE_BINS), "incidence_bins_deg": list(INCIDENCE_BINS_DEG),
                "table_not_near_jump": np.round(self.table[:, :, 0], 6).tolist(),
                "table_near_jump": np.round(self.table[:, :, 1], 6).tolist(),
                "table_beams_not_near_jump": self.table_counts[:, :, 0].tolist(),
                "table_beams_near_jump": self.table_counts[:, :, 1].tolist()}


def _bins(r, inc, edge):
    ri = np.clip(np.searchsorted(RANGE_BINS, r, side="right") - 1, 0, len(RANGE_BINS) - 2)
    ii = np.clip(np.searchsorted(INCIDENCE_BINS_DEG, np.degrees(np.nan_to_num(inc)), side="right") - 1, 0,
                 len(INCIDENCE_BINS_DEG) - 2)
    return ri, ii, (edge <= 2).astype(np.int64)


def fit_dropout(real: np.ndarray, twin: Cast, edge_map: np.ndarray, patch: float = 0.25) -> DropoutModel:
    """Fit :class:`DropoutModel` on a half: ``real`` (N, n) ranges, ``twin`` its cast, ``edge_map`` its jump distances.

    A real reading that is NaN (an erroneous one: :func:`gradedge.io.carmen`'s reader) is
    neither a return nor a no-return: such beams are left out of every rate and count."""
    known = ~np.isnan(real)
    drop = np.isposinf(real)
    hit = np.isfinite(twin.ranges) & known
    miss = ~np.isfinite(twin.ranges) & known
    overall = float(drop[known].mean()) if known.any() else 0.0
    miss_rate = float((drop[miss].sum() + 1.0) / (miss.sum() + 2.0))
    ri, ii, near = _bins(twin.ranges[hit], twin.incidence[hit], edge_map[hit])
    shape = (len(RANGE_BINS) - 1, len(INCIDENCE_BINS_DEG) - 1, 2)
    flat = np.ravel_multi_index((ri, ii, near), shape)
    size = math.prod(shape)
    d = np.bincount(flat, weights=drop[hit].astype(float), minlength=size).reshape(shape)
    n = np.bincount(flat, minlength=size).reshape(shape)
    p_hit = float(drop[hit].mean()) if hit.any() else overall
    table = (d + 2.0 * p_hit) / (n + 2.0)  # two pseudo-beams at the rate of all hits
    keys = np.floor(twin.points[hit] / patch).astype(np.int64)
    uk, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    pd = np.bincount(inv, weights=drop[hit].astype(float), minlength=len(uk))
    pn = np.bincount(inv, minlength=len(uk))
    rates = {(int(a), int(b)): (float(x), float(y)) for (a, b), x, y in zip(uk, pd, pn)}
    return DropoutModel(patch, rates, table, n, miss_rate, overall)


#: A mixed return: a beam beside a jump of the map whose real range lies between the
#: jump's two sides, at least this far (m) from each.
MIXED_MARGIN_M = 0.1


def jump_sides(ranges: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For the beams on either side of a jump between two returns of ``ranges`` ((N, n)):
    (beam mask (N, n) bool, near (N, n) m, far (N, n) m; NaN elsewhere)."""
    r = ranges
    with np.errstate(invalid="ignore"):
        j = np.isfinite(r[:, 1:]) & np.isfinite(r[:, :-1]) & (np.abs(np.diff(r, axis=1)) > JUMP_M)
    near = np.full(r.shape, np.nan)
    far = np.full(r.shape, np.nan)
    lo, hi = np.fmin(r[:, 1:], r[:, :-1]), np.fmax(r[:, 1:], r[:, :-1])
    for sl in (np.s_[:, :-1], np.s_[:, 1:]):
        near[sl] = np.where(j, lo, near[sl])
        far[sl] = np.where(j, hi, far[sl])
    return np.isfinite(near), near, far


def fit_mixed(real: np.ndarray, twin: Cast) -> dict:
    """The share of the beams beside a jump of the map whose real return lies between its
    sides (a footprint on both surfaces), fitted on a half; of the beams with a reading
    (an erroneous, NaN one is neither)."""
    mask, near, far = jump_sides(twin.ranges)
    mask &= ~np.isnan(real)
    r = real[mask]
    with np.errstate(invalid="ignore"):
        mixed = np.isfinite(r) & (r > near[mask] + MIXED_MARGIN_M) & (r < far[mask] - MIXED_MARGIN_M)
    return {"model": f"a beam beside a jump of the map returns a range uniform between its sides (>= "
                     f"{MIXED_MARGIN_M} m from each) with probability rate", "beams": int(mask.sum()),
            "rate": float(mixed.mean()) if mask.any() else 0.0}


def simulate(twin: Cast, noise: NoiseFit, p_drop: np.ndarray, range_max: float, seed: int,
             patch: float = 0.25, mixed_rate: float = 0.0, stream: tuple = ()) -> np.ndarray:
    """(N, n) float: the twin's ranges — the map's, plus σ(r) noise with its tail, rounded to
    the log's quantum; +inf no return.  A beam drops when a uniform draw falls below its
    ``p_drop``, one draw per surface patch (``patch`` m squares of the hit point) and scan,
    one per run of beams the map has nothing for: the real sensor's no-returns come in
    bursts on the same surfaces (fr079: 1.6 runs of no-returns a scan, where independent
    draws gave 7).  A beam beside a jump of the map returns a range between its sides with
    probability ``mixed_rate`` (:func:`fit_mixed`).  Scan k draws from ``default_rng([seed, *stream, k])``
    (``stream``: another draw of the same twin)."""
    N, n = twin.ranges.shape
    out = np.empty((N, n))
    jmask, jnear, jfar = jump_sides(twin.ranges)
    for k in range(N):
        rng = np.random.default_rng([seed, *stream, k])
        r = twin.ranges[k]
        hit = np.isfinite(r)
        # group id of each beam: its patch where the map hits, its run of misses where not
        cell = np.floor(np.nan_to_num(twin.points[k]) / patch).astype(np.int64)
        run = np.cumsum(np.concatenate([[1], hit[1:] != hit[:-1]]))
        key = np.where(hit[:, None], cell, np.column_stack([run, np.full(n, -(10**12))]))
        _, group = np.unique(key, axis=0, return_inverse=True)
        u = rng.random(int(group.max()) + 1)[group.reshape(-1)]
        g, t = rng.standard_normal(n), rng.random(n)
        mix, w = rng.random(n) < mixed_rate, rng.random(n)
        rr = np.where(hit, r, 0.0)
        mix &= jmask[k]
        lo, hi = jnear[k] + MIXED_MARGIN_M, jfar[k] - MIXED_MARGIN_M
        rr = np.where(mix & (hi > lo), lo + w * (hi - lo), rr)
        s = np.where(t < noise.tail_fraction, noise.tail_sigma, noise.sensor_sigma(rr))
        m = rr + s * g
        if noise.quantum:
            m = np.round(m / noise.quantum) * noise.quantum
        out[k] = np.where(hit & (u >= p_drop[k]) & (m <= range_max), m, np.inf)
    return out
