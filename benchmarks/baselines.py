"""How each baseline's cost grows with scan length.  Prints; asserts nothing.

    python benchmarks/baselines.py [--sizes 1000,2000,4000,8000,16000] [--repeat 3]

Two scenes, each seen as one full 360° scan of n samples (γ = 2π/n), so a longer
scan is the same room at a finer angular resolution:

* ``room``: a five-sided room about 20 m × 15 m, sensor off centre, 1 cm noise, 1 %
  of the samples invalid (NaN);
* ``corridor``: a 3 m × 120 m corridor, sensor in the middle, 1 cm noise, 1 %
  invalid: long walls seen at grazing incidence, where the points thin out (the
  case that makes split-and-merge split across gaps again and again).

For each detector (the four baselines, and the gradient and planar detectors for
reference) and each n: milliseconds per scan (``detect``: a fresh detector, ``run``;
CPU time, best of ``--repeat``), and the fitted exponent, the slope of log(time)
against log(n) over the sizes (1 is linear; n log n over 1k–16k gives about 1.1).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import gradedge as ge  # noqa: E402
from tests.helpers import ray_polygon  # noqa: E402

DETECTORS = ("range_jump", "breakpoint", "curvature", "split_merge", "gradient", "planar")
ROOM = np.array([[-8.0, -6.0], [12.0, -5.0], [10.0, 9.0], [-7.0, 7.0], [-9.0, 1.0]])
CORRIDOR = np.array([[-60.0, -1.5], [60.0, -1.5], [60.0, 1.5], [-60.0, 1.5]])


def scene(name, n, seed=0, sigma=0.01, invalid=0.01):
    """(ranges, variances, γ) of one full scan of n samples of the named scene."""
    rng = np.random.default_rng(seed)
    gamma = 2.0 * math.pi / n
    bearings = np.arange(n) * gamma
    if name == "room":
        r = ray_polygon(ROOM, np.array([1.0, 0.5]), bearings)
    else:
        r = ray_polygon(CORRIDOR, np.array([3.0, 0.2]), bearings)
    r = r + rng.normal(0.0, sigma, n)
    r[rng.random(n) < invalid] = np.nan
    return r, np.full(n, sigma**2), gamma


def best_time(fn, repeat):
    best = math.inf
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1000,2000,4000,8000,16000")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--detectors", default=",".join(DETECTORS))
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    names = args.detectors.split(",")
    print(f"ms per scan (detect: fresh detector + run; CPU time, best of {args.repeat}); "
          "exponent = slope of log t vs log n")
    for scene_name in ("room", "corridor"):
        print(f"\n{scene_name}:")
        print(f"  {'detector':12s}" + "".join(f"{n:>10d}" for n in sizes) + "   exponent")
        scans = {n: scene(scene_name, n) for n in sizes}
        for name in names:
            times = []
            for n in sizes:
                r, v, gamma = scans[n]
                times.append(best_time(lambda: ge.detect(r, v, gamma, detector=name), args.repeat))
            slope = np.polyfit(np.log(sizes), np.log(np.maximum(times, 1e-9)), 1)[0]
            print(f"  {name:12s}" + "".join(f"{t * 1e3:10.2f}" for t in times) + f"   {slope:8.2f}")


if __name__ == "__main__":
    main()
