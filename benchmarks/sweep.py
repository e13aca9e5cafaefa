"""Throughput of ``gradedge sweep`` on Dask at 1 and 2 workers.  Prints; asserts nothing.

    python benchmarks/sweep.py [--scene paper_outdoor] [--gates 6 9 12 16] [--seeds 2] [--chance-draws 20]

A grid sweep of the gradient detector's gate × seeds (default 4 × 2 = 8 trials, 2
simulations: the trials of one seed share its scans) is run in this process
(``--workers 0``) and on a :class:`~distributed.LocalCluster` of 1 and of 2 worker
processes, each into a fresh folder.  Printed per run: the wall time of the trials
(cluster start-up, the workers' first imports, and writing the summary and plots
excluded, printed apart), trials/s, and for 2 workers the
parallel efficiency t1 / (2 t2) (1.0 = perfect; the simulations, 2 groups here,
bound it as much as the trials do).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

# benchmarks/sim.py would shadow the sim package: drop this folder from the path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from gradedge.experiments.tools.sweep.runner import open_client, run_sweep  # noqa: E402
from gradedge.experiments.tools.sweep.spec import spec_from_dict  # noqa: E402


def _warm_up():
    """Import what a trial imports, so that the first trial of each worker is not timed with it."""
    import gradedge.experiments.pipeline.scene_run  # noqa: F401
    import gradedge.scenes as scenes
    import gradedge.sim as sim  # noqa: F401

    scenes.load("small")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="paper_outdoor")
    ap.add_argument("--gates", type=float, nargs="+", default=[6.0, 9.0, 12.0, 16.0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--chance-draws", type=int, default=20)
    args = ap.parse_args()
    spec = spec_from_dict({"sweep": {"scene": args.scene, "seeds": list(range(args.seeds)),
                                     "set": [f"experiment.chance_draws={args.chance_draws}"],
                                     "grid": {"detector.gate": args.gates}}})
    n = spec.n_trials
    print(f"sweep of {n} trials ({len(args.gates)} gates x {args.seeds} seeds, {args.seeds} simulations) on "
          f"{args.scene}, chance_draws {args.chance_draws}:")
    times = {}
    for workers in (0, 1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            with open_client(workers) as client:
                t1 = time.perf_counter()
                if client is not None:
                    client.run(_warm_up)
                _warm_up()
                t2 = time.perf_counter()
                result = run_sweep(spec, Path(tmp) / "out", client=client)
        assert result.n_errors == 0, result.rows
        times[workers] = result.timings["run_s"]
        label = "in-process" if workers == 0 else f"{workers} worker{'s' if workers > 1 else ''}"
        start = f", cluster start-up {t1 - t0:.1f} s + imports {t2 - t1:.1f} s" if workers else ""
        print(f"  {label:11s} {times[workers]:6.2f} s  {n / times[workers]:5.2f} trials/s  (then summary and plots "
              f"{result.timings['total_s'] - times[workers]:.1f} s{start})")
    print(f"  parallel efficiency t1 / (2 t2) = {times[1] / (2 * times[2]):.2f}  "
          f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores: other jobs share them)")


if __name__ == "__main__":
    main()
