"""Compiled kernel against the Python reference and a plain C loop.  Prints; asserts nothing.

    python benchmarks/kernel.py [--samples 1000000] [--python-samples 200000]

The stream: a plane at 10 m swept back and forth over ±50° (0.25°, 1 cm noise), one
NaN between sweeps (so each sweep ends with a ``gap`` and starts with a ``resume``).

The plain C loop is built here, at run time, with the system ``cc`` (same flags as the
extension: ``-O2 -ffp-contract=off``) into a temporary directory.  It is the EKF
cycle written the textbook way, with no Python in it: validity check, start from
three samples, both bounds predicted with the closed forms of ``gradedge.model`` and
``P ← J P Jᵀ`` as generic 3×3 products, footnote 4, the gate of Eqs. 8–11, and the
update ``K = P Cᵀ/s``, ``x ← x + K r``, ``P ← (I − K C) P`` as generic 3×3 products,
of both bounds (``both``) or the nearer one (``nearer``).  It keeps no traces and
makes no events (it counts features).  The planar kernel's ratio is to the ``both``
loop.

For each of gradient ``both``/``nearer`` and planar, with the Python and the C
kernel: ``ge.detect`` (a fresh detector, ``run``, traces and events), ``run`` alone,
and ``update()`` called per sample from a Python ``for`` loop; samples/s and the
ratio to the plain C loop.  Times are CPU time of the process (``time.process_time``,
``CLOCK_PROCESS_CPUTIME_ID`` in the C loop; page faults of the trace arrays count),
best of ``--repeat`` runs: on a shared machine wall-clock rates swing by 2x.  Last, ``detect`` of the
unscented detector on the Python and the C kernel (kind "unscented", fully compiled;
benchmarks/unscented.py sets it against the plain C loop on more streams).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import gradedge as ge  # noqa: E402

GAMMA = np.radians(0.25)

PLAIN_C = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef struct { double x[3]; double P[3][3]; } S;

/* f± and its gradient: the closed forms of gradedge.model.bound_parts. */
static int bound(int plus, const double *d, double c1, double c2, double *f, double g[3])
{
    double d0 = d[0], d1 = d[1], d2 = d[2];
    double n_m = 2.0 * d0 * c1 - d1, k = 1.0 + 2.0 * c2, D_m = d0 * k - 2.0 * d1 * c1;
    double num, den, dn[3], dd[3];
    if (!plus) {
        num = d2 * n_m; den = D_m;
        dn[0] = 2.0 * c1 * d2; dn[1] = -d2; dn[2] = n_m;
        dd[0] = k; dd[1] = -2.0 * c1; dd[2] = 0.0;
    } else {
        double L = d0 * d0 + d1 * d1 - 2.0 * d0 * d1 * c1;
        double L0 = 2.0 * d0 - 2.0 * d1 * c1, L1 = 2.0 * d1 - 2.0 * d0 * c1;
        double Q = c1 * d0 * d1 + c1 * d1 * d2 - d1 * d1 - c2 * d0 * d2;
        double Q0 = c1 * d1 - c2 * d2, Q1 = c1 * d0 + c1 * d2 - 2.0 * d1, Q2 = c1 * d1 - c2 * d0;
        double M = 2.0 * L * d1 - Q * n_m;
        double M0 = 2.0 * L0 * d1 - Q0 * n_m - Q * 2.0 * c1;
        double M1 = 2.0 * L1 * d1 + 2.0 * L - Q1 * n_m + Q;
        double M2 = -Q2 * n_m;
        double e = 2.0 * d1 * c1 - d2;
        double G = 2.0 * L * e - Q * D_m;
        num = d2 * M; den = G;
        dn[0] = d2 * M0; dn[1] = d2 * M1; dn[2] = M + d2 * M2;
        dd[0] = 2.0 * L0 * e - Q0 * D_m - Q * k;
        dd[1] = 2.0 * L1 * e + 4.0 * L * c1 - Q1 * D_m + 2.0 * Q * c1;
        dd[2] = -2.0 * L - Q2 * D_m;
    }
    if (den == 0.0) return 0;
    *f = num / den;
    if (!(*f > 0.0 && isfinite(*f))) return 0;
    for (int j = 0; j < 3; j++) g[j] = (dn[j] * den - num * dd[j]) / (den * den);
    return 1;
}

static int predict(int plus, const S *e, double c1, double c2, S *o)
{
    double f, g[3], J[3][3] = {{0, 1, 0}, {0, 0, 1}, {0, 0, 0}}, JP[3][3];
    if (!bound(plus, e->x, c1, c2, &f, g)) return 0;
    for (int j = 0; j < 3; j++) J[2][j] = g[j];
    o->x[0] = e->x[1]; o->x[1] = e->x[2]; o->x[2] = f;           /* Eq. 6 */
    for (int i = 0; i < 3; i++)                                  /* Eq. 7: J P Jᵀ */
        for (int j = 0; j < 3; j++) {
            JP[i][j] = 0.0;
            for (int m = 0; m < 3; m++) JP[i][j] += J[i][m] * e->P[m][j];
        }
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) {
            o->P[i][j] = 0.0;
            for (int m = 0; m < 3; m++) o->P[i][j] += JP[i][m] * J[j][m];
        }
    return 1;
}

static void update(const S *h, double z, double var, S *o)
{
    double s = var + h->P[2][2], K[3], IKC[3][3];
    for (int i = 0; i < 3; i++) K[i] = h->P[i][2] / s;           /* K = P Cᵀ s⁻¹ */
    for (int i = 0; i < 3; i++) o->x[i] = h->x[i] + K[i] * (z - h->x[2]);
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) IKC[i][j] = (i == j) - (j == 2 ? K[i] : 0.0);
    for (int i = 0; i < 3; i++)                                  /* P ← (I − K C) P */
        for (int j = 0; j < 3; j++) {
            o->P[i][j] = 0.0;
            for (int m = 0; m < 3; m++) o->P[i][j] += IKC[i][m] * h->P[m][j];
        }
}

static void carry(S *e, double z, double var)
{
    S o;
    memset(&o, 0, sizeof o);
    o.x[0] = e->x[1]; o.x[1] = e->x[2]; o.x[2] = z;
    for (int i = 0; i < 2; i++) for (int j = 0; j < 2; j++) o.P[i][j] = e->P[i + 1][j + 1];
    o.P[2][2] = var;
    *e = o;
}

static long loop(const double *r, const double *v, long n, int nearer, double gamma, double gate, double rmax)
{
    double c1 = cos(gamma), c2 = cos(2.0 * gamma), sg = sqrt(gate);
    S mi, pl, m, p;
    int have = 0, nstart = 0;
    double sz[2], sv[2];
    long features = 0;
    for (long i = 0; i < n; i++) {
        double z = r[i], var = v[i];
        if (!(z >= 0.0 && z < rmax && var > 0.0 && var < INFINITY)) { have = 0; nstart = 0; continue; }
        if (!have) {
            if (nstart < 2) { sz[nstart] = z; sv[nstart] = var; nstart++; continue; }
            memset(&mi, 0, sizeof mi);
            mi.x[0] = sz[0]; mi.x[1] = sz[1]; mi.x[2] = z;
            mi.P[0][0] = sv[0]; mi.P[1][1] = sv[1]; mi.P[2][2] = var;
            pl = mi; have = 1; nstart = 0;
            continue;
        }
        int hm = predict(0, &mi, c1, c2, &m), hp = predict(1, &pl, c1, c2, &p);
        if (!hm && !hp) { carry(&mi, z, var); if (nearer) pl = mi; else carry(&pl, z, var); continue; }
        double dm = hm ? m.x[2] : rmax, dp = hp ? p.x[2] : rmax;
        double sm = hm ? var + m.P[2][2] : NAN, sp = hp ? var + p.P[2][2] : NAN;
        const S *lo = hm && (!hp || dm <= dp) ? &m : &p, *hi = lo == &m ? (hp ? &p : NULL) : (hm ? &m : NULL);
        double lo_d = lo->x[2], lo_s = lo == &m ? sm : sp;
        double hi_d = hi ? hi->x[2] : rmax, hi_s = hi ? (hi == &m ? sm : sp) : NAN;
        double lower = lo_d - sg * sqrt(lo_s), upper = hi ? hi_d + sg * sqrt(hi_s) : rmax;
        (void)lower; (void)upper;
        double vv, s;
        const S *near;
        if (z < lo_d) { vv = lo_d - z; s = lo_s; near = lo; }                     /* Eqs. 8-9 */
        else if (z > hi_d) { vv = z - hi_d; s = hi_s; near = hi; }
        else { vv = 0.0; near = (!hi || z - lo_d <= hi_d - z) ? lo : hi; s = near == lo ? lo_s : hi_s; }
        double D = vv * vv / s;                                                    /* Eq. 11 */
        if (!isfinite(D) || D > gate) {
            features += D > gate;
            have = 0; nstart = 1; sz[0] = z; sv[0] = var;
            continue;
        }
        if (nearer) { update(near, z, var, &mi); pl = mi; }
        else {
            if (hm) update(&m, z, var, &mi); else carry(&mi, z, var);
            if (hp) update(&p, z, var, &pl); else carry(&pl, z, var);
        }
    }
    return features;
}

int main(int argc, char **argv)
{
    if (argc != 5 && argc != 8) {
        fprintf(stderr, "usage: plain FILE N both|nearer REPEAT [GAMMA GATE RANGE_MAX]\n");
        return 2;
    }
    double gamma = argc == 8 ? atof(argv[5]) : 0.25 * M_PI / 180.0, gate = argc == 8 ? atof(argv[6]) : 9.0;
    double rmax = argc == 8 ? atof(argv[7]) : INFINITY;
    long n = atol(argv[2]);
    int nearer = strcmp(argv[3], "nearer") == 0, repeat = atoi(argv[4]);
    double *buf = malloc(2 * n * sizeof(double));
    FILE *fp = fopen(argv[1], "rb");
    if (!fp || fread(buf, sizeof(double), 2 * n, fp) != (size_t)(2 * n)) { fprintf(stderr, "read failed\n"); return 1; }
    fclose(fp);
    double best = INFINITY;
    long features = 0;
    for (int k = 0; k < repeat; k++) {
        struct timespec t0, t1;
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t0);
        features = loop(buf, buf + n, n, nearer, gamma, gate, rmax);
        clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t1);
        double t = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
        if (t < best) best = t;
    }
    printf("%.6e %ld\n", n / best, features);
    return 0;
}
"""


def stream(n, sigma=0.01, seed=0):
    b = np.arange(-200, 200) * GAMMA
    one = np.append(10.0 / np.cos(b), np.nan)
    rng = np.random.default_rng(seed)
    return np.resize(one, n) + rng.normal(0.0, sigma, n), np.full(n, sigma**2)


def plain_c_loop(z, v, repeat, gamma=None, gate=9.0, range_max=float("inf")):
    """samples/s and features of the plain C loop, per rule; None without a compiler.
    ``gamma`` (rad; default 0.25°), ``gate`` and ``range_max`` (m) as the detector's."""
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        src, exe, data = Path(tmp, "plain.c"), Path(tmp, "plain"), Path(tmp, "samples.bin")
        src.write_text(PLAIN_C)
        built = subprocess.run([cc, "-O2", "-ffp-contract=off", "-std=gnu99", "-o", str(exe), str(src), "-lm"],
                               capture_output=True, text=True)
        if built.returncode != 0:
            print(f"  (plain C loop not built: {built.stderr.strip()[:200]})")
            return None
        np.concatenate([z, v]).tofile(data)
        out = {}
        for rule in ("both", "nearer"):
            extra = [] if gamma is None else [repr(float(gamma)), repr(float(gate)), repr(float(range_max))]
            res = subprocess.run([str(exe), str(data), str(z.size), rule, str(repeat)] + extra,
                                 capture_output=True, text=True, check=True)
            rate, features = res.stdout.split()
            out[rule] = (float(rate), int(features))
        return out


def best_time(fn, repeat):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


def per_sample(det, zl, vl):
    update = det.update
    for z, var in zip(zl, vl):
        update(z, var)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--python-samples", type=int, default=200_000, help="samples for the (slow) Python kernel")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    z, v = stream(args.samples)
    print(f"kernel: {args.samples} samples, plane at 10 m swept over ±50°, 0.25°, 1 cm noise; "
          f"gradedge.KERNEL = {ge.KERNEL!r}")
    plain = plain_c_loop(z, v, 2 * args.repeat)
    if plain is None:
        print("  plain C loop: no C compiler (cc); ratios not shown")
    else:
        for rule, (rate, features) in plain.items():
            print(f"  plain C loop ({rule:6s})                      {rate / 1e6:7.2f} M samples/s   "
                  f"({features} features)")
    kernels = ["python"] + (["c"] if ge.stream.KERNEL_BUILT else [])
    print(f"  {'detector':18s} {'kernel':6s} {'detect':>16s} {'run':>16s} {'update()':>16s}   "
          "ratio to plain C: detect, run, update")
    for name, kw, rule in (("gradient", {"update": "both"}, "both"), ("gradient", {"update": "nearer"}, "nearer"),
                           ("planar", {}, "both")):
        for kernel in kernels:
            m = args.samples if kernel == "c" else min(args.samples, args.python_samples)
            zs, vs = z[:m], v[:m]
            zl, vl = zs.tolist(), vs.tolist()
            det = ge.make_detector(name, GAMMA, kernel=kernel, **kw)
            t_detect = best_time(lambda: ge.detect(zs, vs, GAMMA, detector=name, kernel=kernel, **kw), args.repeat)
            t_run = best_time(lambda: det.run(zs, vs), args.repeat)
            t_update = best_time(lambda: (det.reset(), per_sample(det, zl, vl)), args.repeat)
            rates = [m / t for t in (t_detect, t_run, t_update)]
            label = f"{name} {kw.get('update', '')}".strip()
            line = f"  {label:18s} {kernel:6s} " + " ".join(f"{r / 1e6:10.3f} M/s" + " " * 2 for r in rates)
            if plain is not None:
                line += "   " + ", ".join(f"{r / plain[rule][0]:6.3f}x" for r in rates)
            if m != args.samples:
                line += f"   (on {m})"
            print(line)
    m = min(args.samples, args.python_samples // 4)
    for rule in ("both", "nearer"):
        rates = []
        for kernel, size in (("python", m), ("c", args.samples)):
            t = best_time(lambda: ge.detect(z[:size], v[:size], GAMMA, detector="unscented", update=rule,
                                            kernel=kernel), args.repeat)
            rates.append(f"{kernel} {size / t / 1e6:8.3f} M/s (on {size})")
        print(f"  unscented {rule:6s}   detect: " + ", ".join(rates))


if __name__ == "__main__":
    main()
