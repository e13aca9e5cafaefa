"""A detector of one's own (docs/plugins.md): this file is the plugin, ``range_step:RangeStep``.

    .venv/bin/python docs/examples/range_step.py [--scene built_up] [--gate 0.3] [--out results]

Run as a script it puts the plugin beside the built-in ``range_jump`` (the same rule)
on one simulated scan, then runs the repeatability experiment with it by name, as
``gradedge repeatability --detector range_step:RangeStep`` does (the script's folder
is on ``sys.path``, so ``range_step`` imports; elsewhere: ``PYTHONPATH=docs/examples``).
"""

import math

import gradedge as ge


class RangeStep(ge.Detector):
    """Range step: |r(k) - r(k-1)| > gate (m) between consecutive valid samples."""

    name = "range_step"
    kinds = ("jump",)

    def __init__(self, angle_increment, gate=0.5, range_min=0.0, range_max=math.inf):
        super().__init__(angle_increment, gate, range_min, range_max)

    def reset_track(self):
        self.previous = None  # the range of the last valid sample of this run (m)

    def step(self, k, r, variance):
        previous, self.previous = self.previous, r
        if previous is None:  # the first sample of a run: nothing to compare with
            return None
        D = abs(r - previous)
        trace = ge.Trace(D=D, lower=previous - self.gate, upper=previous + self.gate,
                         d_minus=previous, d_plus=previous, phase=2)
        return ("jump" if D > self.gate else None), trace


def main(argv=None):
    import argparse
    import json

    import numpy as np

    import gradedge.scenes as scenes
    import gradedge.sim as sim
    from gradedge.experiments import cli

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="built_up")
    ap.add_argument("--gate", type=float, default=0.3)
    ap.add_argument("--out", default="results")
    args = ap.parse_args(argv)

    # 1. the class on one scan, and by name beside the built-in with the same rule
    scene = scenes.load(args.scene)
    with sim.World(scene) as world:
        scan = sim.Ladar().scan(world, scene.poses[0], np.random.default_rng(0))
    mine = RangeStep(scan.angle_increment, gate=args.gate, range_max=scan.range_max).run(scan.ranges, scan.variances)
    theirs = ge.detect_scan(scan, detector="range_jump", gate=args.gate)
    print(f"one scan of {args.scene}: range_step {mine.indices.size} features, range_jump {theirs.indices.size}, "
          f"{'the same samples' if np.array_equal(mine.indices, theirs.indices) else 'other samples'}")

    # 2. the experiment with the plugin named as any detector is
    code = cli.main(["-q", "repeatability", "--scene", args.scene, "--detector", "range_step:RangeStep",
                     "--set", f"detector.gate={args.gate}", "--no-figures", "--out", args.out])
    if code:
        raise SystemExit(code)
    with open(f"{args.out}/latest-repeatability/metrics.json", encoding="utf-8") as f:
        h = json.load(f)["repeatability"]["headline"]
    if h["kappa"] is None:  # no feature in any scan: nothing to score
        print(f"repeatability of range_step:RangeStep on {args.scene}: no features")
    else:
        print(f"repeatability of range_step:RangeStep on {args.scene}: kappa {h['kappa']:.3f} "
              f"[{h['kappa_ci95'][0]:.3f}, {h['kappa_ci95'][1]:.3f}]")


if __name__ == "__main__":
    main()
