"""The compiled unscented detector against the plain C loop of the EKF, and its cost per
sample on wall rings.  Prints; asserts nothing.

    python benchmarks/unscented.py [--samples 1000000] [--repeat 5] [--log PATH]

Three streams, each timed as ``ge.detect(..., detector="unscented")`` (per scan where the
stream is made of scans, as ``gradedge detect`` runs it: a fresh detector, traces and
events) and as the plain C loop of benchmarks/kernel.py (the textbook EKF cycle with no
Python, compiled here with ``cc -O2 -ffp-contract=off``; the same γ, gate and range
limit, the scans joined with one NaN between them), both rules; the ratio is the
detector's samples/s over the loop's:

* planes: benchmarks/kernel.py's stream (a plane at 10 m swept over ±50°, 0.25°, 1 cm);
* the shared log: every scan of fr079 (``--log``, default ``$GRADEDGE_FR079`` or
  /work/shared/data/fr079/fr079.log; skipped if absent);
* simulated scans: ``paper_outdoor`` from each of its poses, AMCW noise, seeded.

Then the floor of the eigen-decomposition: the C library calls of one closed form
(acos, cos twice, atan2, cos and sin: the functions Python's :mod:`math` calls, so
none can be replaced without changing bits), in their chain, timed by a C loop built
here as the plain loop is; and the kernel's whole closed form of one P and of two
interleaved (``_kernel.eigh3`` and ``eigh3_pair`` on such P less on diagonal ones,
which return at once: the calls' own cost cancels); each in ns and as a share of the
time a sample may take at 0.3x the plain loop on planes.  The "nearer" rule
decomposes one P a sample, each from the last sample's update, so its decompositions
cannot overlap; the "both" rule decomposes two independent P a sample, interleaved.

Then µs per sample of ``ge.detect`` on a wall ring seen from its centre
(``np.full(n, 10.0)``, variance 1e-4, γ = 2π/n) at 1,440 / 3,600 / 14,400 beams,
noiseless and with 5 mm noise: the bounds whose P has (nearly) repeated eigenvalues,
which once went back to numpy, now cost what the others do.  Times are CPU time of
the process, best of ``--repeat``; the load average is printed with them.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import gradedge as ge  # noqa: E402
from kernel import GAMMA, best_time, plain_c_loop, stream  # noqa: E402

GATE = 16.0  # the detector's default


def joined(scans):
    """The scans as one stream for the plain loop, a NaN between scans (a new track)."""
    z = np.concatenate([np.append(s.ranges, np.nan) for s in scans])
    v = np.concatenate([np.append(s.variances, s.variances[-1]) for s in scans])
    return z, v


def detect_all(scans, rule):
    for s in scans:
        ge.detect(s.ranges, s.variances, s.angle_increment, detector="unscented", update=rule,
                  range_min=s.range_min, range_max=s.range_max)


def simulated_scans():
    import gradedge.scenes as scenes
    import gradedge.sim as sim

    scene = scenes.load("paper_outdoor")
    ladar = sim.Ladar(noise="amcw")
    rng = np.random.default_rng(11)
    with sim.World(scene) as world:
        return [ladar.scan(world, pose, rng=rng) for pose in scene.poses]


def ratios(label, scans, gamma, range_max, repeat):
    """Print the detector's rate and its ratio to the plain loop, per rule; return the
    plain loop's (benchmarks/kernel.py's plain_c_loop) or None."""
    z, v = joined(scans)
    n = sum(s.ranges.size for s in scans)
    plain = plain_c_loop(z, v, 2 * repeat, gamma=gamma, gate=GATE, range_max=range_max)
    for rule in ("both", "nearer"):
        t = best_time(lambda: detect_all(scans, rule), repeat)
        line = f"  {label:28s} {rule:6s} unscented detect {n / t / 1e6:7.3f} M/s"
        if plain is not None:
            line += f"   plain C loop {plain[rule][0] / 1e6:7.3f} M/s   ratio {n / t / plain[rule][0]:6.3f}x"
        print(line)
    return plain


LIBM_CHAIN = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

/* The C library calls of gradedge/_kernel_eigen3.c's closed form, each feeding the
 * next as there (acos -> cos, cos -> ... -> atan2 -> cos, sin -> the next P). */
int main(int argc, char **argv)
{
    long n = atol(argv[1]);
    int repeat = atoi(argv[2]);
    double best = INFINITY, x = 0.3;
    for (int k = 0; k < repeat; k++) {
        struct timespec t0, t1;
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t0);
        for (long i = 0; i < n; i++) {
            double phi = acos(x) / 3.0;
            double hi = cos(phi), lo = cos(phi + 2.0943951023931953);
            double theta = 0.5 * atan2(hi, lo);
            x = 0.25 * (cos(theta) + sin(theta)) + 1e-3 * hi;
        }
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t1);
        double t = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
        if (t < best) best = t;
    }
    printf("%.6e %.17g\n", best / n, x);
    return 0;
}
"""


def libm_chain(repeat, n=1_000_000):
    """Seconds per chain of the closed form's C library calls; None without a compiler."""
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        src, exe = Path(tmp, "chain.c"), Path(tmp, "chain")
        src.write_text(LIBM_CHAIN)
        built = subprocess.run([cc, "-O2", "-ffp-contract=off", "-std=gnu99", "-o", str(exe), str(src), "-lm"],
                               capture_output=True, text=True)
        if built.returncode != 0:
            return None
        res = subprocess.run([str(exe), str(n), str(repeat)], capture_output=True, text=True, check=True)
        return float(res.stdout.split()[0])


def closed_form_cost(repeat, n=200_000):
    """Seconds of the kernel's closed form on one P and on two P interleaved (the "both"
    rule's): ``_kernel.eigh3`` / ``eigh3_pair`` on P with their eigenvalues apart, less
    on diagonal P (which return at their first test; the same call and result tuples).
    None without the kernel."""
    if not ge.stream.KERNEL_BUILT:
        return None
    from gradedge import _kernel

    eigh3, pair = _kernel.eigh3, _kernel.eigh3_pair
    apart, apart2 = (1e-4, 2e-5, 3e-6, 2e-4, 1e-5, 5e-4), (3e-4, -1e-5, 2e-6, 1e-4, 4e-5, 2e-4)
    diagonal = (1e-4, 0.0, 0.0, 2e-4, 0.0, 5e-4)

    def one(a):
        for _ in range(n):
            eigh3(0, *a)

    def two(a, b):
        for _ in range(n):
            pair(a, b)

    t1 = best_time(lambda: one(apart), repeat) - best_time(lambda: one(diagonal), repeat)
    t2 = best_time(lambda: two(apart, apart2), repeat) - best_time(lambda: two(diagonal, diagonal), repeat)
    return t1 / n, t2 / n


class _Scan:
    """The fields of a Scan that the timing needs, for a synthetic stream."""

    def __init__(self, ranges, variances, angle_increment, range_min=0.0, range_max=math.inf):
        self.ranges, self.variances, self.angle_increment = ranges, variances, angle_increment
        self.range_min, self.range_max = range_min, range_max


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000, help="samples of the plane stream")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--log", default=os.environ.get("GRADEDGE_FR079", "/work/shared/data/fr079/fr079.log"))
    args = ap.parse_args()
    print(f"unscented: gradedge.KERNEL = {ge.KERNEL!r}; load average {os.getloadavg()[0]:.2f} "
          f"{os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    z, v = stream(args.samples)
    planes = ratios(f"planes ({args.samples} samples)", [_Scan(z, v, GAMMA)], GAMMA, math.inf, args.repeat)
    if Path(args.log).is_file():
        import gradedge.io as gio

        scans = list(gio.open_scans(args.log))
        ratios(f"shared log ({len(scans)} scans)", scans, scans[0].angle_increment, scans[0].range_max,
               args.repeat)
    else:
        print(f"  shared log: {args.log} not found, skipped")
    scans = simulated_scans()
    ratios(f"simulated ({len(scans)} scans)", scans, scans[0].angle_increment, scans[0].range_max, args.repeat)
    chain, closed = libm_chain(args.repeat), closed_form_cost(args.repeat)
    if chain is not None and closed is not None and planes is not None:
        budget = {rule: 1.0 / (0.3 * planes[rule][0]) for rule in ("both", "nearer")}
        print(f"  a sample at 0.3x the plain loop (planes): nearer {budget['nearer'] * 1e9:5.1f} ns (one P), "
              f"both {budget['both'] * 1e9:5.1f} ns (two P)")
        for what, t, rule in (("the kernel's closed form of one P", closed[0], "nearer"),
                              ("its C library calls alone, in their chain", chain, "nearer"),
                              ("the kernel's closed form of two P, interleaved", closed[1], "both")):
            print(f"    {what:48s} {t * 1e9:6.1f} ns = {t / budget[rule]:4.0%} of {rule}'s")
    print("  wall ring at 10 m from its centre, ge.detect, µs per sample:")
    for sigma in (0.0, 0.005):
        cells = []
        for n in (1440, 3600, 14_400):
            r = np.full(n, 10.0) + (np.random.default_rng(0).normal(0.0, sigma, n) if sigma else 0.0)
            var = np.full(n, 1e-4)
            t = best_time(lambda: ge.detect(r, var, 2.0 * math.pi / n, detector="unscented"), args.repeat)
            cells.append(f"{n:6d} beams {t / n * 1e6:6.3f}")
        print(f"    noise {sigma * 1e3:3.0f} mm:  " + "   ".join(cells))
    print(f"  load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
