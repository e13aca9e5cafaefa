"""Time of the default repeatability run (paper_outdoor, gradient detector).  Prints.

    python benchmarks/repeatability.py [--repeats 3]

The issue's budget is 60 s for the whole default run on a 2-core machine; this
prints each stage (simulation, detection, association + chance baseline, writing
results and figures) and the total, best of ``--repeats``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

# benchmarks/sim.py would shadow the sim package: drop this folder from the path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from experiments.config import ExperimentConfig  # noqa: E402
from experiments.repeatability import run_repeatability  # noqa: E402
from experiments.results import make_run_dir, write_repeatability  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    best = None
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        result = run_repeatability(ExperimentConfig())
        t_run = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as tmp:
            t1 = time.perf_counter()
            write_repeatability(result, make_run_dir(tmp, "bench"), figures=True)
            t_write = time.perf_counter() - t1
        total = time.perf_counter() - t0
        row = dict(result.timings, write_and_figures_s=t_write, run_s=t_run, total_s=total)
        if best is None or total < best["total_s"]:
            best = row
    print(f"default repeatability run (paper_outdoor, {ExperimentConfig().detector.name}), best of {args.repeats}:")
    for k, v in best.items():
        print(f"  {k:22s} {v:7.2f} s")
    m = result.metrics()
    print(f"  repeated from all poses within 1 m: {m['repeated_all']} (chance {m['chance_repeated_all']:.2f})")


if __name__ == "__main__":
    main()
