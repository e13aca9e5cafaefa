"""Sustained per-ring detection rate on an OS1-128's stream: serial, 2 threads, 2 processes.

Usage: ``.venv/bin/python benchmarks/multibeam.py [--detector gradient] [--sweeps 20] [--block 128]``

One OS1-128-like sweep (128 rings × 2048 columns, 10 Hz: 2.62 M samples/s) of the
shipped 3-D scene ``outdoor_3d`` from its first pose is simulated once (Embree if
installed), then streamed ``--sweeps`` times, ``--block`` columns at a time, as the
sensor delivers it, through :class:`gradedge.RingStreams` (one detector per ring, in
this process) and :class:`gradedge.ParallelRingStreams` (the rings split between 2
threads, or 2 worker processes that keep their rings' streams).  Each sweep ends
every ring's scan (``end_sweep``).  It prints samples/s over the whole stream
(blocks sent, events back) against the OS1-128's rate, and the kernel in use
(``gradedge.KERNEL``).  Timings on a shared 2-core machine vary ±30 %.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

_here = Path(__file__).resolve().parent
sys.path[:] = [q for q in sys.path if Path(q or ".").resolve() != _here]

import numpy as np  # noqa: E402

import gradedge as ge  # noqa: E402
import gradedge.scenes as scenes  # noqa: E402
import gradedge.sim as sim  # noqa: E402
from gradedge.sim.world import embree_available  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--detector", default="gradient")
    ap.add_argument("--sweeps", type=int, default=20)
    ap.add_argument("--block", type=int, default=128)
    args = ap.parse_args()
    cfg = sim.sensor_preset("os1_128", sensor_height=1.8)
    scene = scenes.load("outdoor_3d")
    backend = "embree" if embree_available() else "pybullet"
    with sim.World(scene, backend=backend) as world:
        t = time.perf_counter()
        sweep = sim.MultiBeamLadar(cfg).sweep(world, scene.poses[0], np.random.default_rng(0))
        t_sim = time.perf_counter() - t
    r = np.array([s.ranges for s in sweep.rings])
    v = np.array([s.variances for s in sweep.rings])
    n_rings, n = r.shape
    valid = np.mean([s.valid.mean() for s in sweep.rings])
    print(f"OS1-128-like sweep of outdoor_3d: {n_rings} x {n} samples ({valid:.0%} valid), simulated in "
          f"{t_sim:.2f} s ({backend}); sensor rate {cfg.samples_per_second / 1e6:.2f} M samples/s; "
          f"detector {args.detector}, kernel {ge.KERNEL}, blocks of {args.block} columns")
    incs = [s.angle_increment for s in sweep.rings]
    kw = dict(range_min=cfg.range_min, range_max=cfg.range_max)
    total = n_rings * n * args.sweeps

    def stream(st):
        events = 0
        t0 = time.perf_counter()
        for _ in range(args.sweeps):
            for a in range(0, n, args.block):
                events += sum(map(len, st.feed(r[:, a:a + args.block], v[:, a:a + args.block])))
            events += sum(map(len, st.end_sweep()))
        return time.perf_counter() - t0, events

    rows = [("serial (1 process)", lambda: RingStreamsCtx(args.detector, incs, kw))]
    for mode in ("thread", "process"):
        rows.append((f"2 {mode} workers", lambda mode=mode: ge.ParallelRingStreams(args.detector, incs, workers=2,
                                                                            mode=mode, **kw)))
    print(f"{'':<20} {'samples/s':>12} {'x OS1-128':>10} {'events/sweep':>13}")
    for label, make in rows:
        with make() as st:
            st.feed(r[:, :8], v[:, :8])  # start-up (process fork, first calls) out of the timing
            st.end_sweep()
            dt, events = stream(st)
        rate = total / dt
        print(f"{label:<20} {rate / 1e6:>10.2f} M {rate / cfg.samples_per_second:>9.2f}x "
              f"{events / args.sweeps:>13.0f}")


class RingStreamsCtx(ge.RingStreams):
    """RingStreams as a context manager, like ParallelRingStreams."""

    def __init__(self, detector, incs, kw):
        super().__init__(detector, incs, **kw)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass


if __name__ == "__main__":
    main()
