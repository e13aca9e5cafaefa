"""Rays per second of the two ray casting backends of ``gradedge.sim.World``: PyBullet and Embree.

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
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

_here = Path(__file__).resolve().parent
sys.path[:] = [q for q in sys.path if Path(q or ".").resolve() != _here]  # "import sim" must not find sim.py

import numpy as np  # noqa: E402

import gradedge.scenes as scenes  # noqa: E402
import gradedge.sim as sim  # noqa: E402
from gradedge.sim.world import embree_available  # noqa: E402


def _times(fn, repeat):
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return min(out), statistics.median(out)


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
            if kind == "2-D":
                lad = sim.Ladar()
                lad._cull = False
                origin, dirs, _ = lad.rays(world, pose)
                rng_max = lad.config.range_max

                def sweep(lad=lad, world=world):
                    return lad.scan(world, pose, np.random.default_rng(0))
            else:
                lad = sim.MultiBeamLadar(sim.sensor_preset("vlp16", sensor_height=1.8))
                origin, dirs = lad.rays(world, pose)
                rng_max = lad.config.range_max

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


if __name__ == "__main__":
    main()
