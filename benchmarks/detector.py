"""Detector speed and false-alarm figures.  Prints; asserts nothing.

    python benchmarks/detector.py [--samples 1000000]

1. Samples per second of ``feed`` and ``detect`` for each detector on a 10⁶-sample
   stream (a noisy wall swept back and forth, 1 cm noise, 0.25°).
2. False-alarm rate, mean NIS of the nearer bound and of the d⁻ bound, on 10⁵
   samples of a plane at 10 m, for 2 mm, 1 cm and 3 cm noise, both update rules.
3. Corners found in a noisy polygon room (40 seeds × 4 corners) for the same settings.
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


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    args = ap.parse_args()
    speed(args.samples)
    consistency()
    corners()
