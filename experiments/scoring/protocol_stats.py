"""The protocol's statistics: κ, the summary of a table's cell over its windows, the
bootstrap and its interval (:mod:`gradedge.experiments.scoring.protocol`'s module
docstring, "Intervals").

Rates are matches / min(|A|, |B|) per pair of poses (``pairs`` rows: matches, |A|,
|B|); a window's rate is the mean of its pairs' finite rates.  The bootstrap comes in
two forms that give the same numbers from the same resamples (:func:`resamples`, one
generator call for all of them): the reference loops (:func:`_boot_windows`,
:func:`_boot_pairs`) and their batched twins, which do the arithmetic on all of them
at once.
"""

from __future__ import annotations

import functools
import math

import numpy as np

__all__ = ["kappa", "pair_rates", "finite_mean", "finite_nanmean", "finite_row_means", "summary", "resamples",
           "interval", "two_sided_p", "t_central", "t975", "window_parts", "paired_difference_windows"]


def kappa(rate: float, chance: float) -> float | None:
    """(rate − chance) / (1 − chance); None where undefined (a chance of 1, or no rate)."""
    if rate is None or chance is None or not (math.isfinite(rate) and math.isfinite(chance)) or chance >= 1.0:
        return None
    return (rate - chance) / (1.0 - chance)


def pair_rates(pairs: np.ndarray) -> np.ndarray:
    """(pairs,) float: matches / min(|A|, |B|), NaN where either is empty."""
    denom = np.minimum(pairs[:, 1], pairs[:, 2])
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(denom > 0, pairs[:, 0] / np.where(denom > 0, denom, 1.0), np.nan)


def finite_nanmean(m: np.ndarray, axis: int) -> np.ndarray:
    """Mean over ``axis`` of the finite entries; NaN where there is none (no warning)."""
    ok = np.isfinite(m)
    n = ok.sum(axis=axis)
    total = np.where(ok, m, 0.0).sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, total / np.maximum(n, 1), np.nan)


def finite_mean(values: np.ndarray) -> float:
    """The mean of the finite entries of ``values`` (1-D float), NaN where there is none."""
    v = values[np.isfinite(values)]
    return float(v.mean()) if v.size else math.nan


def summary(cells: list, rng: np.random.Generator, bootstrap: int, batched: bool = False) -> dict:
    """Rate, chance, κ, intervals and p-value over the windows of one (ε, count).

    ``cells``: the :class:`gradedge.experiments.scoring.protocol.WindowCell` of every
    window.  ``batched``: the bootstrap's arithmetic on all resamples at once
    (:func:`_boot_windows_batched`, :func:`_boot_pairs_batched`: the same numbers as
    the loops, from the same ``rng`` calls)."""
    w = len(cells)
    rates = np.array([c.rate for c in cells])
    uni = np.array([c.uniform for c in cells])  # (windows, draws)
    rot = np.array([c.rotated for c in cells])
    has = np.isfinite(rates)
    n_pairs = int(sum(np.isfinite(pair_rates(c.pairs)).sum() for c in cells))
    out = {"pairs": n_pairs, "windows": w, "features_per_scan": float(np.mean([len(s) for c in cells
                                                                             for s in c.selected]))}
    if not has.any():
        return {**out, "rate": None, "chance": None, "chance_uniform": None, "chance_rotated": None,
                "chance_ci95": None, "kappa": None, "kappa_ci95": None, "p_value": None,
                "interval_unit": None, "note": "no features"}
    rate = float(rates[has].mean())

    def chance_of(m):  # per-draw means over the windows with a rate
        return finite_nanmean(m[has], axis=0)

    cu, cr = chance_of(uni), chance_of(rot)
    mu, mr = finite_mean(cu), finite_mean(cr)
    stricter = cu if (not math.isfinite(mr) or (math.isfinite(mu) and mu >= mr)) else cr
    chance = finite_mean(stricter)
    k = kappa(rate, chance)
    finite = stricter[np.isfinite(stricter)]
    p = float((1 + np.sum(finite >= rate)) / (1 + finite.size)) if finite.size else None
    # bootstrap: windows when there are several, else the pairs of the one window
    if has.sum() >= 2:
        unit = "windows"
        idx = np.flatnonzero(has)
        wu, wr = finite_nanmean(uni, axis=1), finite_nanmean(rot, axis=1)
        boots = (_boot_windows_batched if batched else _boot_windows)(rng, bootstrap, idx, rates, wu, wr)
    else:
        unit = "pairs"
        pr = pair_rates(cells[int(np.flatnonzero(has)[0])].pairs)  # the one window with a rate
        ok = np.flatnonzero(np.isfinite(pr))
        boots = (_boot_pairs_batched if batched else _boot_pairs)(rng, bootstrap, ok, pr, chance)
    ci = interval(k, boots, int(has.sum()) if unit == "windows" else int(ok.size))
    if ci is not None and finite.size > 1 and chance < 1.0:
        # never narrower than chance's own spread: the rate of random placement at this
        # density over these windows (each draw is one such detector) varies this much
        # too, which a bootstrap of few windows whose rates happen to agree (all 0 on
        # a sparse scene) cannot see
        half = max((ci[1] - ci[0]) / 2.0, 1.960 * float(np.std(finite, ddof=1)) / (1.0 - chance))
        ci = [k - half, k + half]
    if ci is not None:  # κ lies in [−chance / (1 − chance), 1]: a rate is in [0, 1]
        ci = [max(ci[0], -chance / (1.0 - chance)), min(ci[1], 1.0)]
    return {**out, "rate": rate, "chance": chance, "chance_uniform": mu, "chance_rotated": mr,
            "chance_ci95": [float(v) for v in np.percentile(finite, [2.5, 97.5])] if finite.size else None,
            "kappa": k, "kappa_ci95": ci, "p_value": p, "interval_unit": unit}


def _boot_windows(rng: np.random.Generator, bootstrap: int, idx: np.ndarray, rates: np.ndarray, wu: np.ndarray,
                  wr: np.ndarray) -> list:
    """κ of ``bootstrap`` resamples of the windows ``idx`` (the reference loop): each
    resample's rate is the mean of its windows' ``rates``, its chance the stricter of
    the means of their uniform (``wu``) and rotated (``wr``) chance rates (windows, floats)."""
    boots = []
    for s in resamples(rng, bootstrap, idx):
        c = max(finite_mean(wu[s]), finite_mean(wr[s]))
        kb = kappa(float(np.mean(rates[s])), c)
        if kb is not None:
            boots.append(kb)
    return boots


def _boot_pairs(rng: np.random.Generator, bootstrap: int, ok: np.ndarray, pr: np.ndarray, chance: float) -> list:
    """κ of ``bootstrap`` resamples of the one window's pairs ``ok`` (their rates ``pr``)
    against its ``chance`` (the reference loop)."""
    boots = []
    for s in resamples(rng, bootstrap, ok):
        kb = kappa(float(pr[s].mean()), chance)
        if kb is not None:
            boots.append(kb)
    return boots


def finite_row_means(m: np.ndarray) -> np.ndarray:
    """(r,) float: per row of ``m`` (r, c) what :func:`finite_mean` gives for it, NaN for a row
    with no finite entry.

    Bit for bit :func:`finite_mean`'s value: the rows with the same number k of finite
    entries are gathered, those entries in row order, into one (rows, k) array whose
    mean along its contiguous last axis numpy sums row by row exactly as it sums one
    row alone (the same pairwise summation over the same k numbers, then the same
    division); ``tests/unit/experiments/test_protocol_paths.py`` checks it on lengths
    past numpy's unrolled blocks."""
    ok = np.isfinite(m)
    k = ok.sum(axis=1)
    out = np.full(len(m), math.nan)
    for kv in np.unique(k).tolist():
        if kv == 0:
            continue
        rows = np.flatnonzero(k == kv)
        out[rows] = m[rows][ok[rows]].reshape(rows.size, kv).mean(axis=1)
    return out


def resamples(rng: np.random.Generator, bootstrap: int, units: np.ndarray) -> np.ndarray:
    """(bootstrap, units.size): ``bootstrap`` resamples of ``units`` with replacement, from
    one ``rng.integers(0, units.size, size=(bootstrap, units.size))`` read as positions
    into ``units`` (each pick independent and uniform: a resample per row).  No call for
    no resample or no unit."""
    if bootstrap <= 0 or units.size == 0:
        return units[np.zeros((max(bootstrap, 0), units.size), dtype=np.int64)]
    return units[rng.integers(0, units.size, size=(bootstrap, units.size))]


def _boot_windows_batched(rng: np.random.Generator, bootstrap: int, idx: np.ndarray, rates: np.ndarray,
                          wu: np.ndarray, wr: np.ndarray) -> np.ndarray:
    """:func:`_boot_windows`, its arithmetic on all resamples at once (the same values)."""
    s = resamples(rng, bootstrap, idx)
    mu, mr = finite_row_means(wu[s]), finite_row_means(wr[s])
    c = np.where(mr > mu, mr, mu)  # Python's max(mu, mr): mu unless mr is larger, NaN too
    rate = rates[s].mean(axis=1)
    ok = np.isfinite(rate) & np.isfinite(c) & (c < 1.0)  # where kappa() is not None
    return (rate[ok] - c[ok]) / (1.0 - c[ok])


def _boot_pairs_batched(rng: np.random.Generator, bootstrap: int, ok: np.ndarray, pr: np.ndarray,
                        chance: float) -> np.ndarray:
    """:func:`_boot_pairs`, its arithmetic on all resamples at once (the same values)."""
    s = resamples(rng, bootstrap, ok)
    rate = pr[s].mean(axis=1)
    if chance is None or not math.isfinite(chance) or chance >= 1.0:
        return rate[:0]
    rate = rate[np.isfinite(rate)]
    return (rate - chance) / (1.0 - chance)


def t_central(t: float, nu: int) -> float:
    """P(|T| <= t) for Student's t with ``nu`` (>= 1, whole) degrees of freedom, t >= 0:
    the closed forms of Abramowitz & Stegun 26.7.3–26.7.4 in θ = atan(t / √ν) — for odd
    ν (2/π)(θ + sin θ Σ a_j), a_1 = cos θ, a_{j+1} = a_j · 2j/(2j + 1) · cos² θ up to the
    power ν − 2 (ν = 1: 2θ/π); for even ν sin θ Σ b_j, b_0 = 1, b_j = b_{j−1} · (2j − 1)/(2j)
    · cos² θ up to the power ν − 2.  ν terms at most, all positive: exact to rounding, with
    no special function (the default run imports no scipy)."""
    if isinstance(nu, bool) or not isinstance(nu, (int, float, np.integer, np.floating)) or not nu >= 1 \
            or nu != int(nu):
        raise ValueError(f"degrees of freedom must be a whole number >= 1, got {nu!r}")
    nu = int(nu)
    if math.isnan(t):
        return math.nan
    if t == math.inf:
        return 1.0
    theta = math.atan(t / math.sqrt(nu))
    s, c2 = math.sin(theta), math.cos(theta) ** 2
    if nu % 2:
        if nu == 1:
            return 2.0 * theta / math.pi
        term = total = math.cos(theta)
        for j in range(1, (nu - 3) // 2 + 1):
            term *= 2.0 * j / (2.0 * j + 1.0) * c2
            total += term
        return min(1.0, 2.0 / math.pi * (theta + s * total))
    term = total = 1.0
    for j in range(1, (nu - 2) // 2 + 1):
        term *= (2.0 * j - 1.0) / (2.0 * j) * c2
        total += term
    return min(1.0, s * total)


@functools.lru_cache(maxsize=256)
def t975(nu: int) -> float:
    """The 97.5 % quantile of Student's t with ``nu`` degrees of freedom: :func:`t_central`
    = 0.95 solved by bisection to the float's resolution (12.706 at 1, 2.042 at 30, 1.998
    at 63, → 1.960)."""
    lo, hi = 1.959963984540054, 12.7062047361747  # the normal's quantile, and ν = 1's: t975 lies between
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if t_central(mid, nu) < 0.95:
            lo = mid
        else:
            hi = mid
    return hi


def interval(k, boots, units: int):
    """95 % interval of κ from its bootstrap replicates over ``units`` resampled units.

    With few windows a percentile interval of a bootstrapped mean is too narrow (the
    bootstrap's variance is (n − 1)/n of the mean's, and its tails are the sample's):
    over seeds, a random detector's interval held 0 far less than 95 % of the time at
    four windows.  So the interval is κ ± t(0.975, n − 1) · SE (:func:`t975`, at every
    n), with SE the replicates' standard deviation scaled by √(n / (n − 1));
    ``tests/unit/experiments/test_protocol.py`` checks its coverage on a random detector."""
    if k is None or len(boots) < 2 or units < 2:
        return None
    se = _standard_error(boots, units)
    t = t975(units - 1)
    return [k - t * se, k + t * se]


def _standard_error(boots, units: int) -> float:
    """:func:`interval`'s SE: the replicates' spread, scaled by √(n / (n − 1))."""
    return float(np.std(boots, ddof=1)) * math.sqrt(units / (units - 1))


def two_sided_p(k: float, boots, units: int) -> float:
    """The two-sided p-value of ``k`` against 0 that :func:`interval` implies: Student's t
    with n − 1 degrees of freedom (as the interval's) of k / SE, 1 − :func:`t_central`,
    so that p < 0.05 exactly where the 95 % interval excludes 0.  A bootstrap's own tail
    count would be as narrow as its percentiles at few windows (:func:`interval`): it
    once gave p 0.02 beside an interval holding 0.  SE 0: p 1 for k 0, else 0; a k or
    an SE that is no finite number (the interval's bounds are then NaN): None."""
    se = _standard_error(boots, units)
    if not math.isfinite(se) or not math.isfinite(k):
        return None
    if se == 0.0:
        return 1.0 if k == 0.0 else 0.0
    return max(0.0, 1.0 - t_central(abs(k) / se, units - 1))


def window_parts(cells: list) -> tuple:
    """``(rate, chance_uniform, chance_rotated)``, each (windows,) float: per window of one
    cell, its rate and its two chance levels (means over the draws) — what a paired
    difference needs, and what ``metrics.json`` keeps of the headline cell."""
    return (np.array([c.rate for c in cells], dtype=np.float64),
            np.array([finite_mean(c.uniform) for c in cells], dtype=np.float64),
            np.array([finite_mean(c.rotated) for c in cells], dtype=np.float64))


def paired_difference_windows(a: tuple, b: tuple, seed=(0,), bootstrap: int = 1000) -> dict:
    """:func:`gradedge.experiments.scoring.protocol.paired_difference` from the two
    detectors' :func:`window_parts` (the same windows, in the same order); ``bootstrap``
    resamples (the protocol's ``BOOTSTRAP``)."""
    ra, ua, oa = (np.asarray(v, dtype=np.float64) for v in a)
    rb, ub, ob = (np.asarray(v, dtype=np.float64) for v in b)
    if not len(ra) == len(ua) == len(oa) == len(rb) == len(ub) == len(ob):
        raise ValueError(f"the two detectors' parts cover {len(ra)} and {len(rb)} windows: not the same scans")
    ok = np.flatnonzero(np.isfinite(ra) & np.isfinite(rb))
    if ok.size == 0:
        return {"kappa_diff": None, "ci95_low": None, "ci95_high": None, "p_value": None}

    def diff(s):
        ka = kappa(float(ra[s].mean()), max(finite_mean(ua[s]), finite_mean(oa[s])))
        kb = kappa(float(rb[s].mean()), max(finite_mean(ub[s]), finite_mean(ob[s])))
        return None if ka is None or kb is None else ka - kb

    rng = np.random.default_rng(list(seed))
    d0 = diff(ok)
    if ok.size < 2:
        # one window: nothing varies between repetitions to say how sure the difference is
        return {"kappa_diff": d0, "ci95_low": None, "ci95_high": None, "p_value": None, "windows": int(ok.size)}
    boots = [d for d in (diff(s) for s in resamples(rng, bootstrap, ok)) if d is not None]
    if d0 is None or len(boots) < 2:  # no spread to take an interval from
        return {"kappa_diff": d0, "ci95_low": None, "ci95_high": None, "p_value": None, "windows": int(ok.size)}
    boots = np.array(boots)
    lo, hi = interval(d0, boots, ok.size)
    p = two_sided_p(d0, boots, ok.size)
    return {"kappa_diff": float(d0), "ci95_low": float(lo), "ci95_high": float(hi),
            "p_value": None if p is None else float(p),
            "windows": int(ok.size)}
