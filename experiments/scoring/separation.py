"""Repeatability against pose separation: the protocol's pair rates binned by how far
apart, and how differently turned, the two poses of a pair are.

A window of ``P`` poses gives ``P (P − 1) / 2`` pairs ``(i < j)``; each pair with a rate
(:mod:`gradedge.experiments.scoring.protocol`: matches / min(|A|, |B|) over what both
poses see) is put in a bin of its distance ``|xy_i − xy_j|`` (m) and one of its heading
difference (deg, wrapped to [0, 180]).  A bin reports its pairs and their mean rate;
``chance`` is the headline cell's (the run's stricter chance, not the bin's own), and
``kappa`` the bin's rate against it, so the bins compare with each other and with the
headline — a rate that falls with separation is a detector whose features depend on
the viewpoint.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["DISTANCE_BINS_M", "HEADING_BINS_DEG", "by_separation", "pair_separations"]

#: Bin edges of a pair's distance (m) and heading difference (deg); the last bin of
#: each is open above.
DISTANCE_BINS_M = (0.0, 2.0, 5.0, 10.0, 20.0)
HEADING_BINS_DEG = (0.0, 10.0, 30.0, 90.0)


def pair_separations(poses) -> tuple[np.ndarray, np.ndarray]:
    """``(distance_m, heading_deg)``, each (pairs,), of the pairs ``(i < j)`` of ``poses``
    ((P, 3): x m, y m, heading rad) in the order the protocol lists them."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    dist, head = [], []
    for i in range(len(p)):
        for j in range(i + 1, len(p)):
            dist.append(math.hypot(p[j, 0] - p[i, 0], p[j, 1] - p[i, 1]))
            d = (p[j, 2] - p[i, 2]) % (2.0 * math.pi)
            head.append(math.degrees(min(d, 2.0 * math.pi - d)))
    return np.array(dist), np.array(head)


def _pair_rates(pairs: np.ndarray) -> np.ndarray:
    denom = np.minimum(pairs[:, 1], pairs[:, 2])
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(denom > 0, pairs[:, 0] / np.where(denom > 0, denom, 1.0), np.nan)


def _bins(values: np.ndarray, edges) -> list[tuple[float, float | None, np.ndarray]]:
    out = []
    for k, lo in enumerate(edges):
        hi = edges[k + 1] if k + 1 < len(edges) else None
        out.append((lo, hi, (values >= lo) & (values < hi if hi is not None else np.isfinite(values))))
    return out


def by_separation(score, eps: float, count, chance: float | None) -> dict:
    """``{"eps_m", "count", "chance", "note", "distance_m": [...], "heading_deg": [...]}``: per bin ``{"low", "high", "pairs", "rate",
    "kappa"}`` of the cell ``(eps, count)`` of ``score`` (a
    :class:`~gradedge.experiments.scoring.protocol.ProtocolScore`); ``chance`` the headline's
    (module docstring).  A bin without a pair has ``rate`` and ``kappa`` None."""
    rates, dist, head = [], [], []
    for cell, poses in zip(score.cells[(eps, count)], score.poses):
        r = _pair_rates(np.asarray(cell.pairs, dtype=np.float64).reshape(-1, 3))
        d, h = pair_separations(poses)
        if len(d) != len(r):
            raise ValueError(f"a window of {len(poses)} poses has {len(r)} pairs, expected {len(d)}")
        rates.append(r)
        dist.append(d)
        head.append(h)
    rates = np.concatenate(rates) if rates else np.zeros(0)
    dist = np.concatenate(dist) if dist else np.zeros(0)
    head = np.concatenate(head) if head else np.zeros(0)
    ok = np.isfinite(rates)

    def rows(values, edges):
        out = []
        for lo, hi, sel in _bins(values, edges):
            s = sel & ok
            rate = float(rates[s].mean()) if s.any() else None
            kappa = None
            if rate is not None and chance is not None and chance < 1.0:
                kappa = (rate - chance) / (1.0 - chance)
            out.append({"low": lo, "high": hi, "pairs": int(s.sum()), "rate": rate, "kappa": kappa})
        return out

    return {"eps_m": eps, "count": count, "chance": chance,
            "note": "rate per bin of pose separation; kappa against the headline's chance (the run's, not the bin's)",
            "distance_m": rows(dist, DISTANCE_BINS_M), "heading_deg": rows(head, HEADING_BINS_DEG)}
