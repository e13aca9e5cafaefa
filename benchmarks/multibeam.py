"""Sustained per-ring detection rate on an OS1-128's stream: serial, 2 threads, 2 processes, as ratios.

Usage: ``.venv/bin/python benchmarks/multibeam.py [--detector gradient] [--sweeps 10] [--block 128] [--repeats 5]``

One OS1-128-like sweep (128 rings × 2048 columns, 10 Hz: 2.62 M samples/s) of the
shipped 3-D scene ``outdoor_3d`` from its first pose is simulated once (Embree if
installed), then streamed ``--sweeps`` times, ``--block`` columns at a time, as the
sensor delivers it, through :class:`gradedge.RingStreams` (one detector per ring, in
this process, one compiled call per block where the detector is compiled) and
:class:`gradedge.ParallelRingStreams` (the rings shared between the calling thread and
a helper thread, or split between 2 worker processes that keep their rings' streams).
Each sweep ends every ring's scan (``end_sweep``).  A fourth row, "ring by ring", is
``RingStreams(..., blockwise=False)``: a Python call per ring and block, the serial
path before the block call, which serial must not fall behind.

The machine is shared, so absolute rates move 2-5x with its load: the modes run
interleaved, ``--repeats`` rounds, each mode's best round kept, and every row
prints its ratio to the serial row of the same run, with the load average (1 min)
before and after.  The events of every mode are checked equal to the serial ones.
"""

from __future__ import annotations

import argparse
import os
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
    ap.add_argument("--sweeps", type=int, default=10)
    ap.add_argument("--block", type=int, default=128)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    load0 = os.getloadavg()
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
          f"detector {args.detector}, kernel {ge.KERNEL}, blocks of {args.block} columns, "
          f"{os.cpu_count()} cores")
    incs = [s.angle_increment for s in sweep.rings]
    kw = dict(range_min=cfg.range_min, range_max=cfg.range_max)
    total = n_rings * n * args.sweeps

    def stream(st):
        events = []
        t0 = time.perf_counter()
        for _ in range(args.sweeps):
            for a in range(0, n, args.block):
                events.append(st.feed(r[:, a:a + args.block], v[:, a:a + args.block]))
            events.append(st.end_sweep())
        return time.perf_counter() - t0, events

    makers = {
        "serial": lambda: RingStreamsCtx(args.detector, incs, kw),
        "ring by ring": lambda: RingStreamsCtx(args.detector, incs, kw, blockwise=False),
        "2 threads": lambda: ge.ParallelRingStreams(args.detector, incs, workers=2, mode="thread", **kw),
        "2 processes": lambda: ge.ParallelRingStreams(args.detector, incs, workers=2, mode="process", **kw),
    }
    pools = {label: make() for label, make in makers.items()}
    best = dict.fromkeys(pools, float("inf"))
    want = None
    try:
        for st in pools.values():
            st.feed(r[:, :8], v[:, :8])  # start-up (process fork, first calls) out of the timing
            st.end_sweep()
        for _ in range(args.repeats):
            for label, st in pools.items():
                dt, events = stream(st)
                best[label] = min(best[label], dt)
                if want is None:
                    want = events
                elif events != want:
                    raise SystemExit(f"{label}: events differ from the serial ones")
    finally:
        for st in pools.values():
            st.__exit__(None, None, None)
    load1 = os.getloadavg()
    blockwise = pools["serial"].blockwise
    print(f"one block call per block without the GIL: {'yes' if blockwise else 'no (ring by ring)'}; "
          f"best of {args.repeats} interleaved rounds of {total / 1e6:.1f} M samples; "
          f"{sum(len(e) for block in want for e in block) / args.sweeps:.0f} events/sweep")
    print(f"{'':<14} {'samples/s':>12} {'x OS1-128':>10} {'x serial':>9}")
    for label in pools:
        rate = total / best[label]
        print(f"{label:<14} {rate / 1e6:>10.2f} M {rate / cfg.samples_per_second:>9.2f}x "
              f"{best['serial'] / best[label]:>8.2f}x")
    print(f"load average (1 min) {load0[0]:.2f} before, {load1[0]:.2f} after, on {os.cpu_count()} cores")


class RingStreamsCtx(ge.RingStreams):
    """RingStreams as a context manager, like ParallelRingStreams; ``blockwise=False``
    feeds it ring by ring (each ring's own ``feed``)."""

    def __init__(self, detector, incs, kw, blockwise=True):
        super().__init__(detector, incs, blockwise=blockwise, **kw)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass


if __name__ == "__main__":
    main()
