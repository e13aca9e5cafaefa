"""A scene, one simulated scan, a detector, a plot: the Python API in a dozen lines.

    .venv/bin/python docs/examples/one_scan.py [--scene built_up] [--pose 0] [--detector gradient] [--out scan.png]
"""

import argparse

import numpy as np

import gradedge as ge
import gradedge.scenes as scenes
import gradedge.sim as sim
from gradedge.experiments.viz.scan_plot import plot_scan


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="built_up")
    ap.add_argument("--pose", type=int, default=0)
    ap.add_argument("--detector", default="gradient")
    ap.add_argument("--out", default="scan.png")
    args = ap.parse_args(argv)

    scene = scenes.load(args.scene)                      # a shipped scene, or a path to a scene file
    ladar = sim.Ladar()                                  # the default 2-D AMCW ladar (0.25 degrees)
    with sim.World(scene) as world:                      # the meshes, loaded for ray casting
        scan = ladar.scan(world, scene.poses[args.pose], np.random.default_rng(0))
    detection = ge.detect_scan(scan, detector=args.detector)   # events and per-sample traces
    truth = sim.scan_truth(scan, scene)                  # the true discontinuities this scan sees
    print(f"{len(scan)} samples, {int(scan.valid.sum())} returns, {detection.indices.size} features, "
          f"{len(truth)} true discontinuities")
    ax = plot_scan(scan, detection, truth, title=f"{scene.name}, pose {args.pose}, {args.detector}")
    ax.figure.savefig(args.out, dpi=150, bbox_inches="tight")
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
