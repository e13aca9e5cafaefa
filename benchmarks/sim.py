"""Simulator throughput on paper_outdoor: ladar.scan against bare rayTestBatch.

Usage: ``.venv/bin/python benchmarks/sim.py [--repeat N] [--scene NAME]``

Prints the scene's load time (TOML → mesh arrays) and world build time (meshes →
PyBullet BVH), then, for the default AMCW config (1440 samples × 5 sub-rays) and the
ideal line-of-sight config (1440 rays), the time of one sweep by

* bare ``p.rayTestBatch`` over all the sweep's rays (what one would cast without
  the harness),
* bare ``p.rayTestBatch`` over the rays ``Ladar.scan`` actually casts (it skips the
  samples whose bearing meets no object's bounding patch: misses by construction,
  byte-identical scans; ``Ladar.rays``),
* ``Ladar.scan``: the whole harness (culling, ray directions, chunked casting,
  result parsing, incidence, phasor sum, noise, Scan), with the inside check of
  the pose cached as it is after a world's first scan there; the first scan in a
  fresh world and the uncached inside check are timed once, apart.

Issue 3 asks that the harness add under 20 % over bare rayTestBatch: the line
"against bare rayTestBatch of the whole sweep" is that comparison; the line after
it is the harness's own work on top of the rays it does cast.  Both baselines cast
sample-major, as ``Ladar.scan`` does.  Timings on a shared 2-core machine vary ±30 %.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

# Run as a script, this file's folder is sys.path[0] and "import sim" would import
# this very file (benchmarks/sim.py) instead of the sim package: drop the folder.
_here = Path(__file__).resolve().parent
sys.path[:] = [q for q in sys.path if Path(q or ".").resolve() != _here]

import numpy as np  # noqa: E402
import pybullet as p  # noqa: E402

import gradedge.scenes as scenes  # noqa: E402
import gradedge.sim as sim  # noqa: E402


def _best(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times), statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--scene", default="paper_outdoor")
    args = ap.parse_args()

    t = time.perf_counter()
    scene = scenes.load(args.scene)
    t_load = time.perf_counter() - t
    t = time.perf_counter()
    world = sim.World(scene)
    t_world = time.perf_counter() - t
    print(f"scene {scene.name}: {len(scene.objects)} objects, {scene.triangle_count():,} triangles, "
          f"{world.n_bodies} bodies")
    print(f"  scenes.load   {t_load * 1e3:8.1f} ms")
    print(f"  sim.World     {t_world * 1e3:8.1f} ms")

    pose = scene.poses[0]
    for label, ladar in (("amcw (default)", sim.Ladar()), ("ideal", sim.Ladar(noise="ideal"))):
        c = ladar.config
        n_rays = c.n_samples * c.sub_rays
        # the whole sweep, as one would cast it without the harness (sample-major) ...
        origin = np.array([pose[0], pose[1], c.height_for(scene)])
        dirs = ladar.directions(pose[2]).reshape(-1, 3)
        sweep_from = np.ascontiguousarray(np.broadcast_to(origin, dirs.shape))
        sweep_to = np.ascontiguousarray(sweep_from + dirs * c.range_max)
        # ... and the rays ladar.scan casts: those that may meet the scene
        origin, dirs, kept = ladar.rays(world, pose)
        cast_from = np.ascontiguousarray(np.broadcast_to(origin, dirs.shape))
        cast_to = np.ascontiguousarray(cast_from + dirs * c.range_max)
        rng = np.random.default_rng(0)
        with sim.World(scene) as fresh:  # the first scan of a world pays one-time set-up
            t = time.perf_counter()
            ladar.scan(fresh, pose, rng)
            t_first = time.perf_counter() - t
        ladar.scan(world, pose, rng)  # warm up (and cache the inside check)

        def bare(frm, to):
            for s in range(0, frm.shape[0], sim.MAX_BATCH):
                p.rayTestBatch(frm[s:s + sim.MAX_BATCH], to[s:s + sim.MAX_BATCH], numThreads=0,
                               physicsClientId=world.client)

        jobs = {"sweep": lambda: bare(sweep_from, sweep_to), "cast": lambda: bare(cast_from, cast_to),
                "scan": lambda: ladar.scan(world, pose, rng)}
        # interleave so that load from other users hits all alike
        best = {k: [] for k in jobs}
        med = {k: [] for k in jobs}
        for _ in range(3):
            for k, fn in jobs.items():
                b_, m_ = _best(fn, max(1, args.repeat // 3))
                best[k].append(b_)
                med[k].append(m_)
        tw, tc, ts = (min(best[k]) for k in ("sweep", "cast", "scan"))
        mw, mc, ms = (statistics.median(med[k]) for k in ("sweep", "cast", "scan"))
        n_cast = cast_from.shape[0]
        print(f"{label}: {c.n_samples} samples × {c.sub_rays} sub-rays = {n_rays} rays a sweep; ladar.scan casts "
              f"{n_cast} of them ({len(kept) if kept is not None else c.n_samples} samples), the rest miss every patch")
        print(f"  bare rayTestBatch, whole sweep  {tw * 1e3:7.2f} ms  {n_rays / tw:12,.0f} rays/s  (median {mw * 1e3:.2f} ms)")
        print(f"  bare rayTestBatch, cast rays    {tc * 1e3:7.2f} ms  {n_cast / tc:12,.0f} rays/s  (median {mc * 1e3:.2f} ms)")
        print(f"  ladar.scan                      {ts * 1e3:7.2f} ms  {n_rays / ts:12,.0f} sweep rays/s  (median {ms * 1e3:.2f} ms)")
        print(f"  ladar.scan against bare rayTestBatch of the whole sweep  {100.0 * (ts - tw) / tw:+6.1f} %")
        print(f"  harness work on top of casting its own rays             {100.0 * (ts - tc) / tc:+6.1f} %"
              f"  ({(ts - tc) * 1e3:.2f} ms)")
        print(f"  first scan in a fresh world (one-time set-up, uncached inside check)  {t_first * 1e3:.2f} ms")
    inside = []
    with sim.World(scene) as fresh:
        for q in scene.poses:
            t = time.perf_counter()
            fresh.inside((q[0], q[1], sim.LadarConfig().height_for(scene)))
            inside.append(time.perf_counter() - t)
    print("world.inside, once per pose (then cached): "
          + ", ".join(f"{v * 1e3:.2f}" for v in inside) + " ms at the scene's poses")
    t = time.perf_counter()
    truth = sim.scan_truth(sim.Ladar().scan(world, pose, np.random.default_rng(0)), scene)
    print(f"scan_truth: {len(truth)} records in {(time.perf_counter() - t) * 1e3:.1f} ms (scan included)")
    world.close()


if __name__ == "__main__":
    main()
