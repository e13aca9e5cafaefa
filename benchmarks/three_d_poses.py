"""A long 3-D sequence: the peak memory of 48 poses against that of the 6-pose run.

Usage: ``.venv/bin/python benchmarks/three_d_poses.py [--sensor vlp16 --sensor os1_128] [--poses 48]``

For each sensor (default ``vlp16``; ``os1_128`` takes many minutes) two fresh processes,
one after the other:

* **6 poses**: ``gradedge -q repeatability3d --sensor S --no-figures`` on ``outdoor_3d``
  (its six poses in one window, each at the protocol's realisations);
* **48 poses**: the same on a copy of ``outdoor_3d`` with 48 poses — its six and 42
  more drawn (seeded) over its open area, at least 1.2 m apart, in random headings —
  in windows of six (``--set protocol.poses_per_window=6``: eight windows of nearby
  poses, each at every realisation; the table scored window by window).

It prints each one's time and peak RSS (its own rusage, from ``wait4``), the ratio of
the peaks (the issue's target: at most 1.5x) and of the times (linear in the poses:
8x), and the load average before and after.  Absolute times move 2-5x with the
machine's load; the ratios, taken in one run, much less.  The same 48 poses in one
window (every pose paired with every other: 1,128 pairs a realisation against 15) are
what the option is for: ``--one-window`` runs that too (with the paper's radius at
0.2 m, as at 1 m its association of 48 poses passes the search's bound).
"""

from __future__ import annotations

import argparse
import os
import random
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _timed(argv: list[str]) -> tuple[float, float]:
    """(wall s, peak RSS MiB) of one child process (its own rusage, from wait4)."""
    t = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    code = os.waitstatus_to_exitcode(status)
    if code:
        raise SystemExit(f"{' '.join(argv)} exited with {code}")
    return wall, usage.ru_maxrss / 1024.0


def long_copy(path: Path, n_poses: int, seed: int = 48) -> Path:
    """Write ``outdoor_3d`` with ``n_poses`` poses (its own first) to ``path``; returns it."""
    from gradedge.scenes import scene_path

    text = scene_path("outdoor_3d").read_text(encoding="utf-8")
    m = re.search(r"poses_deg = \[\n(.*?)\n\]", text, re.S)
    poses = [[float(v) for v in line.strip().rstrip(",").strip("[]").split(",")] for line in m.group(1).splitlines()]
    rnd = random.Random(seed)
    while len(poses) < n_poses:  # the open area of the six poses, not too close to another
        x, y = rnd.uniform(19.0, 30.0), rnd.uniform(11.0, 24.0)
        if all((x - p[0]) ** 2 + (y - p[1]) ** 2 >= 1.2 ** 2 for p in poses):
            poses.append([x, y, rnd.uniform(-180.0, 180.0)])
    body = "poses_deg = [\n" + "\n".join(f"    [{x:.3f}, {y:.3f}, {h:.2f}]," for x, y, h in poses) + "\n]"
    path.write_text(text[:m.start()] + body + text[m.end():], encoding="utf-8")
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sensor", action="append", help="a multi-beam preset (default vlp16; repeat for more)")
    ap.add_argument("--poses", type=int, default=48, help="poses of the long copy (default 48)")
    ap.add_argument("--one-window", action="store_true", help="also the long copy's poses all in one window")
    args = ap.parse_args()
    gradedge = str(Path(sys.executable).with_name("gradedge"))
    print(f"outdoor_3d: 6 poses against {args.poses} in windows of 6, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.2f} before")
    with tempfile.TemporaryDirectory() as tmp:
        scene = str(long_copy(Path(tmp) / "outdoor_3d_long.toml", args.poses))
        for sensor in args.sensor or ["vlp16"]:
            base = [gradedge, "-q", "repeatability3d", "--sensor", sensor, "--no-figures"]
            six = _timed(base + ["--out", str(Path(tmp) / f"{sensor}-6")])
            many = _timed(base + ["--scene", scene, "--set", "protocol.poses_per_window=6",
                                  "--out", str(Path(tmp) / f"{sensor}-{args.poses}")])
            print(f"{sensor}: 6 poses {six[0]:.1f} s, {six[1]:.0f} MiB peak; {args.poses} poses in windows of 6 "
                  f"{many[0]:.1f} s, {many[1]:.0f} MiB peak: peak {many[1] / six[1]:.2f}x (target <= 1.5x), "
                  f"time {many[0] / six[0]:.1f}x for {args.poses / 6:.0f}x the poses")
            if args.one_window:
                one = _timed(base + ["--scene", scene, "--set", "experiment.radius=0.2", "--set",
                                     "experiment.radii=[0.1, 0.2]", "--out", str(Path(tmp) / f"{sensor}-one")])
                print(f"{sensor}: {args.poses} poses in one window (paper radius 0.2 m) {one[0]:.1f} s, "
                      f"{one[1]:.0f} MiB peak: {one[1] / six[1]:.2f}x the 6-pose peak")
    print(f"load {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()
