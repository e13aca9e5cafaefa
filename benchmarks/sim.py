"""Simulator throughput on paper_outdoor: ladar.scan against bare rayTestBatch.

Usage: ``.venv/bin/python benchmarks/sim.py [--repeat N] [--scene NAME]``

Prints the scene's load time (TOML → trimesh meshes) and world build time (meshes →
PyBullet BVH), then rays per second of ``Ladar.scan`` (the whole harness: inside
check, ray directions, chunked casting, result parsing, phasor sum, noise, Scan)
and of bare ``p.rayTestBatch`` on the very same rays, for the default AMCW config
(1440 samples × 5 sub-rays) and the ideal line-of-sight config (1440 rays).  The
harness should add under 20 %.  Timings on a shared 2-core machine vary ±30 %.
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

import scenes  # noqa: E402
import sim  # noqa: E402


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
        origin = np.array([pose[0], pose[1], c.sensor_height])
        # the very rays ladar.scan casts, in its (sub-ray-major) order
        dirs = np.ascontiguousarray(ladar.directions(pose[2]).transpose(1, 0, 2).reshape(-1, 3))
        frm = np.ascontiguousarray(np.broadcast_to(origin, dirs.shape))
        to = np.ascontiguousarray(frm + dirs * c.range_max)
        rng = np.random.default_rng(0)
        ladar.scan(world, pose, rng)  # warm up (and cache the inside check)

        def bare():
            for s in range(0, n_rays, sim.MAX_BATCH):
                p.rayTestBatch(frm[s:s + sim.MAX_BATCH], to[s:s + sim.MAX_BATCH], numThreads=0,
                               physicsClientId=world.client)

        def harness():
            ladar.scan(world, pose, rng)

        # interleave so that load from other users hits both alike
        b_best, s_best, b_med, s_med = [], [], [], []
        for _ in range(3):
            bb, bm = _best(bare, max(1, args.repeat // 3))
            sb, sm = _best(harness, max(1, args.repeat // 3))
            b_best.append(bb), s_best.append(sb), b_med.append(bm), s_med.append(sm)
        tb, ts = min(b_best), min(s_best)
        print(f"{label}: {c.n_samples} samples × {c.sub_rays} sub-rays = {n_rays} rays a scan")
        print(f"  bare rayTestBatch {tb * 1e3:7.2f} ms  {n_rays / tb:12,.0f} rays/s   (median {statistics.median(b_med) * 1e3:.2f} ms)")
        print(f"  ladar.scan        {ts * 1e3:7.2f} ms  {n_rays / ts:12,.0f} rays/s   (median {statistics.median(s_med) * 1e3:.2f} ms)")
        print(f"  harness overhead  {100.0 * (ts - tb) / tb:6.1f} %")
    t = time.perf_counter()
    truth = sim.scan_truth(sim.Ladar().scan(world, pose, np.random.default_rng(0)), scene)
    print(f"scan_truth: {len(truth)} records in {(time.perf_counter() - t) * 1e3:.1f} ms (scan included)")
    world.close()


if __name__ == "__main__":
    main()
