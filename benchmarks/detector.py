"""Detector speed and false-alarm figures.  Prints; asserts nothing.

    python benchmarks/detector.py [--samples 1000000]

1. Samples per second of ``feed`` and ``detect`` for each detector on a 10⁶-sample
   stream (a noisy wall swept back and forth, 1 cm noise, 0.25°).
2. False-alarm rate, mean NIS of the nearer bound and of the d⁻ bound, on 10⁵
   samples of a plane at 10 m, for 2 mm, 1 cm and 3 cm noise, both update rules.
3. Corners found in a noisy polygon room (40 seeds × 4 corners) for the same settings.
4. Why ``update="both"`` is the default of ``GradientEdgeDetector`` (the figures its
   docstring points to), per update rule and noise level on the same plane (0.25°,
   gate 9): the false-alarm rate by position in the track (samples since the track
   started; the first gated sample is position 3), mean and median NIS of each
   bound's filter (χ²₁: mean 1, median 0.455), the median gate width
   ``upper − lower`` (mm and in σ), and the corners of the noisy room found.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import gradedge as ge  # noqa: E402
from tests.helpers import plane_ranges, ray_polygon  # noqa: E402

GAMMA = np.radians(0.25)


def stream(n, sigma, rng):
    b = np.arange(-200, 200) * GAMMA
    one = np.append(plane_ranges(10.0, 0.0, b), np.nan)
    truth = np.resize(one, n)
    return truth + rng.normal(0, sigma, n), np.full(n, sigma**2)


def speed(n):
    rng = np.random.default_rng(0)
    z, v = stream(n, 0.01, rng)
    print(f"speed: {n} samples, noisy wall, 0.25°")
    for name in sorted(ge.DETECTORS):
        det = ge.make_detector(name, GAMMA)
        m = n if name != "unscented" else n // 10
        t0 = time.perf_counter()
        det.feed(z[:m], v[:m])
        t_feed = time.perf_counter() - t0
        t0 = time.perf_counter()
        ge.detect(z[:m], v[:m], GAMMA, detector=name)
        t_detect = time.perf_counter() - t0
        print(f"  {name:10s} feed {m / t_feed:10.0f} samples/s   detect {m / t_detect:10.0f} samples/s   (on {m})")


def consistency():
    print("false alarms on a plane at 10 m, 10^5 samples (Gaussian tail at gate 9: 0.27 %)")
    for sigma in (0.002, 0.01, 0.03):
        for name in ("gradient", "unscented"):
            for rule in ("nearer", "both"):
                z, v = stream(100_000, sigma, np.random.default_rng(1))
                res = ge.detect(z, v, GAMMA, detector=name, update=rule)
                run = res.phase == 2
                near_m = np.abs(z - res.d_minus) <= np.abs(z - res.d_plus)
                d = np.where(near_m, res.d_minus, res.d_plus)
                s = np.where(near_m, res.s_minus, res.s_plus)
                ok = run & np.isfinite(s)
                okm = run & np.isfinite(res.s_minus)
                nis = np.mean(((z - d) ** 2 / s)[ok])
                nis_m = np.mean(((z - res.d_minus) ** 2 / res.s_minus)[okm])
                print(f"  σ={sigma * 1000:4.0f} mm {name:9s} {rule:6s} false alarms {100 * res.indices.size / run.sum():5.2f} %"
                      f"   NIS nearer {nis:5.3f}   NIS d⁻ {nis_m:5.3f}")


def corners():
    print("corners of a noisy room (4 corners x 40 seeds; within 3 samples)")
    b = np.arange(1440) * GAMMA
    verts = np.array([[-8, -6], [12, -5], [10, 9], [-7, 7]], float)
    o = np.array([1.0, 0.5])
    r = ray_polygon(verts, o, b)
    cb = np.mod(np.arctan2(verts[:, 1] - o[1], verts[:, 0] - o[0]), 2 * np.pi) / GAMMA
    for sigma in (0.002, 0.01, 0.03):
        for name, rule in (("gradient", "nearer"), ("gradient", "both"), ("planar", None)):
            hit = false = 0
            for seed in range(40):
                z = r + np.random.default_rng(seed).normal(0, sigma, r.size)
                kw = {"update": rule} if rule else {}
                idx = ge.detect(z, np.full(z.size, sigma**2), GAMMA, detector=name, **kw).indices
                near = np.abs(idx[:, None] - cb[None, :]) <= 3
                hit += near.any(0).sum()
                false += (~near.any(1)).sum()
            print(f"  σ={sigma * 1000:4.0f} mm {name:9s} {rule or '':6s} corners {hit:3d}/160   other features/scan {false / 40:5.2f}")


POSITION_BINS = ((3, 10), (10, 100), (100, 300), (300, None))  # [lo, hi) samples into a track


def track_positions(n, events):
    """(n,) int: position of each sample in the track it was gated by (first sample 0).

    A track starts at sample 0, at each ``resume`` after a gap and at each
    ``gradient`` event; the sample that broke the gate starts the next track but is
    counted at its position in the track it broke.
    """
    start = np.zeros(n, dtype=np.int64)
    broke = []
    for e in events:
        if e.kind in ("gradient", "resume"):
            start[e.index] = e.index
        if e.kind == "gradient":
            broke.append(e.index)
    start = np.maximum.accumulate(start)
    pos = np.arange(n) - start
    broke = np.array(broke, dtype=np.int64)
    broke = broke[broke > 0]
    pos[broke] = broke - start[broke - 1]
    return pos


def corners_found(rule, sigma, seeds=40, gate=None, false_alarms=False):
    """Corners of the noisy room found within 3 samples, of 4 × seeds.

    ``gate`` is the detector's gate (None: its default).  With ``false_alarms`` also
    returns the features more than 3 samples from every corner, per scan, as a third
    value ``(hit, 4 * seeds, false_per_scan)``.
    """
    b = np.arange(1440) * GAMMA
    verts = np.array([[-8, -6], [12, -5], [10, 9], [-7, 7]], float)
    o = np.array([1.0, 0.5])
    r = ray_polygon(verts, o, b)
    cb = np.mod(np.arctan2(verts[:, 1] - o[1], verts[:, 0] - o[0]), 2 * np.pi) / GAMMA
    kw = {} if gate is None else {"gate": gate}
    hit = false = 0
    for seed in range(seeds):
        z = r + np.random.default_rng(seed).normal(0, sigma, r.size)
        idx = ge.detect(z, np.full(z.size, sigma**2), GAMMA, detector="gradient", update=rule, **kw).indices
        near = np.abs(idx[:, None] - cb[None, :]) <= 3
        hit += near.any(0).sum()
        false += (~near.any(1)).sum()
    if false_alarms:
        return hit, 4 * seeds, false / seeds
    return hit, 4 * seeds


def _bin_select(pos, lo, hi):
    return (pos >= lo) & ((pos < hi) if hi is not None else True)


def mechanism(samples=100_000):
    print(f"why update='both': gradient detector, plane at 10 m, 0.25°, gate 9, {samples} samples"
          " (sweeps of 400 with a gap between, so tracks are < 400 long)")
    bins = " ".join(f"{lo}-{hi}" if hi else f">={lo}" for lo, hi in POSITION_BINS)
    print(f"  FA %: false-alarm rate by track position [{bins}] and overall (Gaussian tail 0.27 %)")
    print("  NIS: mean/median of (z - d)^2/s for each bound's own prediction (chi2_1: 1.00/0.455)")
    print(f"  gate: median upper - lower, overall (mm, σ) and by track position [{bins}] (σ)")
    print("  at nearer-only alarms: samples flagged by 'nearer' and gated silently by 'both',"
          " median gate width both/nearer")
    for sigma in (0.002, 0.01, 0.03):
        z, v = stream(samples, sigma, np.random.default_rng(1))
        runs = {rule: ge.detect(z, v, GAMMA, detector="gradient", update=rule) for rule in ("nearer", "both")}
        alarms = {}
        for rule, res in runs.items():
            gated = res.phase == 2
            pos = track_positions(z.size, res.events)
            alarm = np.zeros(z.size, dtype=bool)
            alarm[res.indices] = True
            alarms[rule] = alarm
            rates = " ".join(f"{100 * alarm[sel].sum() / max(sel.sum(), 1):4.2f}"
                             for sel in (gated & _bin_select(pos, lo, hi) for lo, hi in POSITION_BINS))
            nis = {}
            for name, d, s in (("d-", res.d_minus, res.s_minus), ("d+", res.d_plus, res.s_plus)):
                ok = gated & np.isfinite(s)
                x = (z - d)[ok] ** 2 / s[ok]
                nis[name] = f"{np.mean(x):5.2f}/{np.median(x):4.2f}"
            width = res.upper - res.lower
            finite = gated & np.isfinite(width)
            w = np.median(width[finite])
            by_pos = " ".join(f"{np.median(width[finite & _bin_select(pos, lo, hi)]) / sigma:4.1f}"
                              for lo, hi in POSITION_BINS)
            hit, total = corners_found(rule, sigma)
            print(f"  σ={sigma * 1000:3.0f} mm {rule:6s} FA % {rates}  all {100 * alarm[gated].sum() / gated.sum():4.2f}"
                  f" | NIS d- {nis['d-']} d+ {nis['d+']} | gate {1000 * w:5.1f} mm {w / sigma:4.1f}σ [{by_pos}]"
                  f" | corners {hit}/{total}")
        nb = runs["nearer"], runs["both"]
        only = alarms["nearer"] & ~alarms["both"] & (nb[0].phase == 2) & (nb[1].phase == 2)
        ratio = (nb[1].upper - nb[1].lower)[only] / (nb[0].upper - nb[0].lower)[only]
        print(f"  σ={sigma * 1000:3.0f} mm at {only.sum()} nearer-only alarms: gate width both/nearer median"
              f" {np.median(ratio):4.2f} (quartiles {np.quantile(ratio, 0.25):4.2f}-{np.quantile(ratio, 0.75):4.2f})")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    args = ap.parse_args()
    speed(args.samples)
    consistency()
    corners()
    mechanism()
