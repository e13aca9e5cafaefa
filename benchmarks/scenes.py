"""Scene loading at the sizes the limits of ``scenes/limits.py`` are set by.

Usage: ``.venv/bin/python benchmarks/scenes.py [--poses N ...]``

Prints, each in a fresh process (so the resident memory is that one scene's):

* ``mesh_example``: load (TOML, mesh files, tessellation, truth) and PyBullet world
  build;
* one block tessellated to about 120,000 and 480,000 triangles (the latter near
  ``MAX_OBJECT_TRIANGLES``): load, world build, one default sweep, peak resident
  memory;
* with ``--poses N``: a default ``gradedge repeatability`` (no figures) on
  ``paper_outdoor`` with N poses on a grid over its yard, and on the ``small`` scene
  with N poses all within 3 m of each other (every feature in reach of every pose,
  the association's worst case): the figures ``MAX_POSES`` is set by.  50 poses take
  5-10 s each.

Timings on a shared 2-core machine vary ±30 %.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_PROBE = r"""
import resource, sys, time
import numpy as np
import gradedge.scenes as scenes
import gradedge.sim as sim
what = sys.argv[1]
t0 = time.perf_counter()
if what == "mesh_example":
    s = scenes.load("mesh_example")
else:
    e = float(what)
    s = scenes.from_dict({"scene": {"name": "big", "poses_deg": [[0, 0, 0]], "max_edge": e},
                          "objects": [{"name": "b", "kind": "block", "pose": {"x": 20.0, "y": 0.0},
                                       "params": {"length": 15.0, "width": 15.0, "height": 10.0}}]})
t1 = time.perf_counter()
with sim.World(s) as w:
    t2 = time.perf_counter()
    sim.Ladar().scan(w, s.poses[0], np.random.default_rng(0))
    t3 = time.perf_counter()
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(f"{s.name:>12} {s.triangle_count():>9,} triangles: load {t1 - t0:6.2f} s, world {t2 - t1:6.2f} s, "
      f"first sweep {t3 - t2:6.3f} s, peak memory {rss:5.0f} MB")
"""


def _probe(what: str) -> None:
    out = subprocess.run([sys.executable, "-c", _PROBE, what], cwd=ROOT, capture_output=True, text=True,
                         env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    print(out.stdout.strip() or out.stderr.strip().splitlines()[-1])


def _poses_run(n: int, scene_name: str) -> None:
    """A default run on ``small`` with n poses within 3 m of each other, or on
    ``paper_outdoor`` with n poses on a grid over its 12 x 11 m yard."""
    text = (ROOT / "scenes" / f"{scene_name}.toml").read_text(encoding="utf-8")
    if scene_name == "small":
        poses = [((i % 10) * 0.3 - 1.5, (i // 10) * 0.3 - 1.5, i * 3.6) for i in range(n)]
    else:
        rows = max(1, -(-n // 10))
        poses = [(17 + (i % 10) * 1.3, 10 + (i // 10) * 11.0 / rows, (i * 37) % 360 - 180) for i in range(n)]
    listed = ", ".join(f"[{x:.2f}, {y:.2f}, {h:.1f}]" for x, y, h in poses)
    text, done = re.subn(r"poses_deg = \[\s*(\[[^]]*\],?\s*)+\]", f"poses_deg = [{listed}]", text)
    if done != 1:  # the scene file's format moved on: say so rather than time the wrong scene
        raise SystemExit(f"benchmarks/scenes.py: no 'poses_deg = [[...]]' list in {scene_name}.toml to replace")
    with tempfile.TemporaryDirectory() as d:
        scene = Path(d) / f"{scene_name}{n}.toml"
        scene.write_text(text, encoding="utf-8")
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-m", "gradedge.experiments.cli", "repeatability", "--scene", str(scene),
                              "--no-figures", "--quiet", "--out", str(Path(d) / "out")], cwd=ROOT,
                             env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"}, capture_output=True, text=True)
        how = "clustered within 3 m" if scene_name == "small" else "over the yard"
        tail = f" ({out.stderr.strip().splitlines()[-1]})" if out.returncode and out.stderr.strip() else ""
        print(f"{scene_name} with {n} poses {how}: gradedge repeatability {time.perf_counter() - t0:.1f} s "
              f"(exit {out.returncode}){tail}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, nargs="*", default=[], help="also time runs with these pose counts")
    args = ap.parse_args()
    _probe("mesh_example")
    for e in ("0.1", "0.05"):
        _probe(e)
    for n in args.poses:
        for scene_name in ("paper_outdoor", "small"):
            _poses_run(n, scene_name)


if __name__ == "__main__":
    main()
