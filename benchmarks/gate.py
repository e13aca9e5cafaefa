"""The gradient detector's gate (D = v²/s > gate, Eq. 11), swept.  Prints; asserts nothing.

    python benchmarks/gate.py [--scenes paper_outdoor built_up] [--rules both nearer] [--seeds 3]
                              [--gates 4 6 9 12 16 20 25]

For each scene the scans are simulated once per seed (seeds 0..n-1) and every gate
and update rule is run on the same scans (``run_experiment(..., shared=)``,
default ``chance_draws``).  Per gate, the mean over seeds of:

repeatability (association radius 1 m; :mod:`gradedge.experiments.scoring`)
    ``feat/pose``  features per pose;
    ``gain``  all-pose groups beyond those of the free sky edges (``gain_all``),
    with its range over seeds; ``chance``  ``chance_gain_all``; ``ratio``  mean over
    seeds of ``ratio_gain_all`` (a seed whose chance draws never hit contributes its
    lower bound ``ratio_gain_all_gt`` and the mean is printed ``> X``); ``pooled``
    mean gain / mean chance gain (steadier when chance is a fraction of a group);
    the same for groups seen from at least two poses (``_at_least_two``);
    ``rep``  plain ``repeated_all``.
truth (simulator)
    ``P``, ``R``  precision and recall at the derived crease (``truth["crease_deg"]``,
    printed in the header) and 0.3 m; ``P30``, ``R30``  the same at crease 30°,
    0.3 m from ``truth["curve"]``; ``rep_rec``  ``truth["repeatable_recall"]``: the
    scene edges seen from every pose that a feature of every pose lies at.
noisy room (``benchmarks/detector.py`` ``corners_found``: 4 corners × 40 seeds)
    corners found within 3 samples of 160, and features more than 3 samples from
    every corner per scan, at σ = 2 mm, 1 cm, 3 cm.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

# benchmarks/sim.py would shadow the sim package: drop this folder from the path and
# import the room benchmark through the repository root.
_HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))

import gradedge.scenes as scenes  # noqa: E402
from benchmarks.detector import corners_found  # noqa: E402
from gradedge.experiments.config import ExperimentConfig  # noqa: E402
from gradedge.experiments.pipeline.experiment import run_experiment, shared_windows  # noqa: E402
from gradedge.experiments.run_config import RunConfig  # noqa: E402

GATES = (4.0, 6.0, 9.0, 12.0, 16.0, 20.0, 25.0)
SIGMAS = (0.002, 0.01, 0.03)


def _ratio(metrics, key):
    """(value, is_lower_bound) of a ratio of the metrics."""
    if metrics.get(key) is not None:
        return float(metrics[key]), False
    if metrics.get(key + "_gt") is not None:
        return float(metrics[key + "_gt"]), True
    return float("nan"), False


def _curve_point(truth, crease, tol):
    for c in truth["curve"]:
        if abs(c["crease_deg"] - crease) < 1e-9 and abs(c["tolerance_m"] - tol) < 1e-9:
            return c["precision"], c["recall"]
    return float("nan"), float("nan")


def _fmt_ratio(values, bounds):
    m = float(np.mean(values))
    return (">" if any(bounds) else " ") + (f"{m:6.1f}" if m >= 10 else f"{m:6.2f}")


def _pooled(gain, chance):
    g, c = float(np.mean(gain)), float(np.mean(chance))
    if c <= 0:
        return "   inf"
    return f"{g / c:6.1f}" if g / c >= 10 else f"{g / c:6.2f}"


def sweep_scene(name, rules, seeds, gates=GATES):
    scene = scenes.load(name)
    base = ExperimentConfig(scene=name)
    print(f"\n== {name}: {len(scene.poses)} poses, seeds {list(seeds)}, chance_draws {base.chance_draws}, "
          f"radius {base.radius} m, truth tolerance {base.truth_tolerance} m")
    if len(scene.poses) < 2:
        print("  fewer than 2 poses: skipped")
        return
    rows = {}  # (rule, gate) -> list of per-seed dicts
    creases = set()
    for seed in seeds:
        shared = shared_windows(RunConfig(base.replace(seed=seed)), scene=scene)
        for rule in rules:
            for g in gates:
                res = run_experiment(RunConfig(base.replace(detector={"gate": g, "update": rule}, seed=seed)),
                                     shared=shared, scene=scene).paper
                m = res.metrics()
                t = m["truth"]
                creases.add(t["crease_deg"])
                r_all, b_all = _ratio(m, "ratio_gain_all")
                r_two, b_two = _ratio(m, "ratio_gain_at_least_two")
                p30, r30 = _curve_point(t, 30.0, 0.3)
                rows.setdefault((rule, g), []).append({
                    "fpp": float(np.mean(m["features_per_pose"])),
                    "gain": m["gain_all"], "chance": m["chance_gain_all"], "ratio": r_all, "ratio_lb": b_all,
                    "gain2": m["gain_at_least_two"], "chance2": m["chance_gain_at_least_two"], "ratio2": r_two,
                    "ratio2_lb": b_two, "rep": m["repeated_all"],
                    "P": t["precision"], "R": t["recall"], "P30": p30, "R30": r30,
                    "rep_rec": t["repeatable_recall"] if t["repeatable_recall"] is not None else float("nan"),
                    "rep_n": t["repeatable"],
                })
    print(f"   headline crease (derived) {sorted(creases)} deg; repeatable scene edges "
          f"{sorted({r['rep_n'] for v in rows.values() for r in v})}")
    head = (f"  {'rule':6s} {'gate':>4s} | {'feat/pose':>9s} | {'gain':>5s} {'(range)':>7s} {'chance':>6s}"
            f" {'ratio':>7s} {'pooled':>6s} | {'gain2':>5s} {'chance2':>7s} {'ratio2':>7s} {'pooled2':>7s} |"
            f" {'rep':>5s} |"
            f" {'P':>5s} {'R':>5s} | {'P30':>5s} {'R30':>5s} | {'rep_rec':>7s}")
    print(head)
    print("  " + "-" * (len(head) - 2))
    for rule in rules:
        for g in gates:
            v = rows[(rule, g)]

            def col(k):
                return np.array([r[k] for r in v], dtype=float)

            gains = col("gain")
            print(f"  {rule:6s} {g:4.0f} | {col('fpp').mean():9.1f} | {gains.mean():5.2f} "
                  f"{f'({gains.min():.0f}-{gains.max():.0f})':>7s} {col('chance').mean():6.2f} "
                  f"{_fmt_ratio(col('ratio'), [r['ratio_lb'] for r in v])} {_pooled(gains, col('chance'))} | "
                  f"{col('gain2').mean():5.2f} {col('chance2').mean():7.2f} "
                  f"{_fmt_ratio(col('ratio2'), [r['ratio2_lb'] for r in v])} "
                  f"{_pooled(col('gain2'), col('chance2')):>7s} | "
                  f"{col('rep').mean():5.2f} | {col('P').mean():5.3f} {col('R').mean():5.3f} | "
                  f"{col('P30').mean():5.3f} {col('R30').mean():5.3f} | {np.nanmean(col('rep_rec')):7.3f}")


def room(rules, gates=GATES):
    print("\n== noisy room (4 corners x 40 seeds, 0.25°): corners found /160, other features per scan")
    head = f"  {'rule':6s} {'gate':>4s} | " + " | ".join(f"σ={s * 1000:2.0f} mm corners  false" for s in SIGMAS)
    print(head)
    print("  " + "-" * (len(head) - 2))
    for rule in rules:
        for g in gates:
            cells = []
            for s in SIGMAS:
                hit, total, false = corners_found(rule, s, gate=g, false_alarms=True)
                cells.append(f"{'':8s}{hit:3d}/{total}  {false:5.2f}")
            print(f"  {rule:6s} {g:4.0f} | " + " | ".join(cells))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["paper_outdoor", "built_up"])
    ap.add_argument("--rules", nargs="+", default=["both", "nearer"], choices=["both", "nearer"])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--gates", nargs="+", type=float, default=list(GATES))
    args = ap.parse_args()
    t0 = time.perf_counter()
    print(f"gradient detector gate sweep: gates {args.gates}, update rules {args.rules}")
    for name in args.scenes:
        sweep_scene(name, args.rules, range(args.seeds), args.gates)
    room(args.rules, args.gates)
    print(f"\ntotal {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
