"""The 3-D repeatability run against its floor, as a ratio, for each sensor.

Usage: ``.venv/bin/python benchmarks/three_d.py [--sensor vlp16 --sensor os1_128] [--repeats 3]``

For each sensor (default ``vlp16``; ``os1_128`` takes minutes and several GB) two fresh
processes are timed, interleaved, ``--repeats`` rounds, each one's best kept:

* **the run**: ``gradedge -q repeatability3d --sensor S --no-figures`` on ``outdoor_3d``
  (every pose's sweeps at each of the protocol's realisations, the paper's 3-D counts
  with their chance and mesh-edge truth, the per-feature protocol's table);
* **its floor**: a process that imports the library, loads the scene, builds its
  world (Embree where installed, as the run), casts each pose's sweep once and measures
  it at each realisation (the run's ``protocol.repeats``), and runs every sweep's rings
  through the compiled :class:`gradedge.RingStreams` — what the run cannot do without,
  no scoring, truth or output.

It prints both times, the ratio (the issue's target: at most 3×), the peak RSS of
each and the load average (1 min) before and after.  Absolute times move 2-5× with the
machine's load; the ratio, taken in one run, much less.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FLOOR = """
import sys, numpy as np
import gradedge as ge, gradedge.scenes as scenes, gradedge.sim as sim
from gradedge.sim.world import embree_available
sensor, repeats = sys.argv[1], int(sys.argv[2])
cfg = sim.sensor_preset(sensor, sensor_height=1.8)
scene = scenes.load("outdoor_3d")
ladar = sim.MultiBeamLadar(cfg)
events = 0
with sim.World(scene, backend="embree" if embree_available() else "pybullet") as world:
    rng = np.random.default_rng(0)
    for pose in scene.poses:
        geometry = ladar.geometry(world, pose)
        for _ in range(repeats):
            sweep = ladar.measure(geometry, rng)
            streams = ge.RingStreams("gradient", [s.angle_increment for s in sweep.rings],
                                     range_min=cfg.range_min, range_max=cfg.range_max)
            r = np.array([s.ranges for s in sweep.rings]); v = np.array([s.variances for s in sweep.rings])
            events += sum(map(len, streams.feed(r, v))) + sum(map(len, streams.end_sweep()))
print(events)
"""


def _timed(argv: list[str]) -> tuple[float, float]:
    """(wall s, peak RSS MiB) of one child process (its own rusage, from wait4)."""
    t = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise SystemExit(f"{argv[0]} exited with {proc.returncode}")
    return wall, usage.ru_maxrss / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sensor", action="append", help="a multi-beam preset (default vlp16; repeat for more)")
    ap.add_argument("--repeats", type=int, default=3, help="rounds of the two processes, interleaved")
    args = ap.parse_args()
    exe = Path(sys.executable)
    gradedge = str(exe.with_name("gradedge"))
    from gradedge.experiments.run_config import PROTOCOL_DEFAULTS

    realisations = int(PROTOCOL_DEFAULTS.get("repeats", 8))
    print(f"outdoor_3d, {realisations} realisations a pose, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.2f} before")
    for sensor in args.sensor or ["vlp16"]:
        runs, floors = [], []
        with tempfile.TemporaryDirectory() as tmp:
            for k in range(args.repeats):
                floors.append(_timed([str(exe), "-c", FLOOR, sensor, str(realisations)]))
                runs.append(_timed([gradedge, "-q", "repeatability3d", "--sensor", sensor, "--no-figures",
                                    "--out", str(Path(tmp) / f"r{k}")]))
        run, floor = min(runs), min(floors)
        print(f"{sensor}: run {run[0]:.2f} s ({run[1]:.0f} MiB peak), floor {floor[0]:.2f} s ({floor[1]:.0f} MiB): "
              f"{run[0] / floor[0]:.2f}x its floor (target <= 3x)")
    print(f"load {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()
