"""Rays per second of the two ray casting backends of ``gradedge.sim.World`` (PyBullet, Embree); Embree's against the bare call.

Usage: ``.venv/bin/python benchmarks/raycast.py [--repeat N]``

Two workloads, each cast whole (no culling) through ``World.cast`` (what
``Ladar.scan`` and ``MultiBeamLadar.sweep`` call: chunking, result parsing, object
ids; normals parsed on demand for PyBullet, always for Embree):

* the 2-D scene ``paper_outdoor``: the default ladar's sweep from the first pose,
  1440 samples × 5 sub-rays = 7200 rays;
* the 3-D scene ``outdoor_3d``: a VLP-16 sweep from the first pose, 16 rings × 1800
  samples = 28,800 rays.

For each it prints the world build time, the best and median time of one cast over
``--repeat`` runs and the rays/s of the best, then whole simulated sweeps
(``Ladar.scan`` and ``MultiBeamLadar.sweep``: casting plus the harness's model).
PyBullet casts with ``numThreads=0`` (Bullet picks; both cores here); Embree (through
embreex) on one thread.  Timings on a shared 2-core machine vary ±30 %.

Then the embree backend against its limit, the bare embreex call it makes
(``EmbreeScene.run(origins_f32, directions_f32, dists=far, output=1)`` on the same
triangles and rays, its float32 arrays made before the clock starts), timed in the same
run, interleaved, best of ``--repeat``: ``World.cast`` with the compiled float64 pass
(``gradedge.sim.embree_backend.KERNEL == "c"``, when built) and with numpy's, each as a
ratio of the bare call's time to its own (1.0: nothing around the bare call), with the
load average.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

_here = Path(__file__).resolve().parent
sys.path[:] = [q for q in sys.path if Path(q or ".").resolve() != _here]  # "import sim" must not find sim.py

import numpy as np  # noqa: E402

import gradedge.scenes as scenes  # noqa: E402
import gradedge.sim as sim  # noqa: E402
import gradedge.sim.embree_backend as embree_backend  # noqa: E402
from gradedge.sim.world import embree_available  # noqa: E402


def _times(fn, repeat):
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return min(out), statistics.median(out)


def _rays(scene, world, kind):
    """(origin (3,), directions (n, 3), range m, the sensor) of the workload of scene
    ``kind`` from its first pose, unculled (the 2-D ladar's culling off)."""
    pose = scene.poses[0]
    if kind == "2-D":
        lad = sim.Ladar()
        lad._cull = False
        origin, dirs, _ = lad.rays(world, pose)
    else:
        lad = sim.MultiBeamLadar(sim.sensor_preset("vlp16", sensor_height=1.8))
        origin, dirs = lad.rays(world, pose)
    return origin, dirs, lad.config.range_max, lad


def against_bare_call(repeat: int) -> None:
    """``World(..., backend="embree").cast`` against the bare embreex call, per scene."""
    kernels = ["c", "python"] if embree_backend.EMBREE_HITS_UNAVAILABLE is None else ["python"]
    print(f"\nembree backend against the bare embreex call (ratio = bare time / cast time, best of {repeat}, "
          f"interleaved; load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} before):")
    for name, kind in (("paper_outdoor", "2-D"), ("outdoor_3d", "3-D")):
        scene = scenes.load(name)
        world = sim.World(scene, backend="embree")
        origin, dirs, rng_max, _ = _rays(scene, world, kind)
        # the bare call on an Embree scene of the same triangles, built the same way
        bare = embree_backend.EmbreeCaster(scene.objects, [o.triangles for o in scene.objects])
        o32 = np.empty(dirs.shape, dtype=np.float32)
        o32[:] = origin - bare.centre
        d32 = dirs.astype(np.float32)
        far = float((np.array([rng_max]) * (1.0 + 1e-5) + 1e-3).astype(np.float32)[0])
        jobs = ["bare", *kernels]
        best = dict.fromkeys(jobs, np.inf)
        saved = embree_backend.KERNEL
        try:
            for r in range(repeat):
                for job in jobs[r % len(jobs):] + jobs[:r % len(jobs)]:  # each goes first in turn
                    embree_backend.KERNEL = saved if job == "bare" else job
                    t = time.perf_counter()
                    if job == "bare":
                        bare.run(o32, d32, far)
                    else:
                        world.cast(origin, dirs, rng_max)
                    best[job] = min(best[job], time.perf_counter() - t)
        finally:
            embree_backend.KERNEL = saved
        ratios = "  ".join(f"cast ({'compiled' if k == 'c' else 'numpy'} pass) {best[k] * 1e3:.2f} ms = "
                           f"{best['bare'] / best[k]:.2f}x" for k in kernels)
        print(f"  {name:<14} {dirs.shape[0]:>6} rays  bare {best['bare'] * 1e3:.2f} ms  {ratios}")
        world.close()
        bare.close()
    print(f"  load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20)
    args = ap.parse_args()
    backends = ["pybullet"] + (["embree"] if embree_available() else [])
    if len(backends) == 1:
        print("embreex is not installed: only PyBullet is measured (pip install 'gradedge[embree]')")
    print(f"{'scene':<14} {'rays':>6} {'backend':<9} {'build':>7} {'cast best':>10} {'median':>8} {'rays/s':>10}"
          f" {'sweep best':>11}")
    for name, kind in (("paper_outdoor", "2-D"), ("outdoor_3d", "3-D")):
        scene = scenes.load(name)
        pose = scene.poses[0]
        rates = {}
        for be in backends:
            t = time.perf_counter()
            world = sim.World(scene, backend=be)
            build = time.perf_counter() - t
            origin, dirs, rng_max, lad = _rays(scene, world, kind)
            if kind == "2-D":
                def sweep(lad=lad, world=world):
                    return lad.scan(world, pose, np.random.default_rng(0))
            else:
                def sweep(lad=lad, world=world):
                    return lad.sweep(world, pose, np.random.default_rng(0))
            sweep()  # one-time set-up (the inside check of the pose) out of the timings
            best, med = _times(lambda: world.cast(origin, dirs, rng_max, normals=False), args.repeat)
            s_best, _ = _times(sweep, max(3, args.repeat // 4))
            rates[be] = dirs.shape[0] / best
            print(f"{name:<14} {dirs.shape[0]:>6} {be:<9} {build:>6.2f}s {best * 1e3:>8.1f}ms {med * 1e3:>6.1f}ms "
                  f"{rates[be] / 1e6:>8.2f} M {s_best * 1e3:>9.1f}ms")
            world.close()
        if len(rates) == 2:
            print(f"{'':<14} embree / pybullet: {rates['embree'] / rates['pybullet']:.1f}x per ray")
    if "embree" in backends:
        against_bare_call(max(args.repeat, 30))


if __name__ == "__main__":
    main()
