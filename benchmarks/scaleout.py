"""Throughput of a run on Dask at 1 and 2 local workers.  Prints; asserts nothing.

    python benchmarks/scaleout.py [--log LOG] [--max-windows N] [--compare] [--repeats 1]

``repeatability --log`` (default the shared fr079 log, its default protocol table) is
run in this process and on a local cluster of 1 and of 2 worker processes
(:func:`gradedge.experiments.tools.sweep.cluster.open_client`, one thread each), each
as ``run_experiment(config, client=client)``
(:mod:`gradedge.experiments.pipeline.window_tasks`): windows per second, and the
ratio of 2 workers' throughput to 1 worker's.  ``--compare`` also times ``compare`` on
``small`` (every built-in detector; runs per second).  Every result is checked equal to
the in-process one.

``GRADEDGE_THREADS=1`` is set for this process and the workers it starts, so that a
worker is one core: by default a task splits its chance draws over every core
(:func:`gradedge.experiments.scoring.assoc_dispatch.batch_threads`), and one worker
would then already use both cores of a 2-core machine.  Cluster start-up and the
workers' first imports are excluded (printed apart).  The CPU seconds of this process
and of the workers are printed beside the wall time, and the load average before and
after: on a machine other jobs share, the ratio of wall times says little, and the CPU
seconds say whether the cluster added work.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ["GRADEDGE_THREADS"] = "1"  # before anything sizes its threads; the workers inherit it
# benchmarks/sim.py would shadow the sim package: drop this folder from the path.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

from gradedge.experiments.tools.sweep.cluster import open_client  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FR079 = Path(os.environ.get("GRADEDGE_FR079") or ROOT.parent / "shared" / "data" / "fr079" / "fr079.log")


def _warm_up():
    """Import what a window's tasks import, so that no worker's first task is timed with it."""
    import gradedge.experiments.pipeline.log_run  # noqa: F401
    import gradedge.experiments.pipeline.three_d_run  # noqa: F401
    import gradedge.experiments.pipeline.window_tasks  # noqa: F401
    import gradedge.experiments.scoring.protocol  # noqa: F401
    import gradedge.experiments.tools.compare  # noqa: F401
    import gradedge.scenes as scenes
    import gradedge.sim  # noqa: F401

    scenes.load("small")


def _cpu(client) -> tuple:
    """(CPU seconds of this process, summed over the workers' processes) so far: what a
    run costs whatever else the machine runs (the wall time is shared with other jobs)."""
    here = time.process_time()
    there = 0.0 if client is None else sum(client.run(time.process_time).values())
    return here, there


def _load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def _time_log(config, client, repeats: int):
    from gradedge.experiments.pipeline.experiment import run_experiment

    best, metrics = None, None
    for _ in range(repeats):
        t = time.perf_counter()
        result = run_experiment(config, client=client)
        s = time.perf_counter() - t
        best = s if best is None else min(best, s)
        metrics = result.metrics()
    return best, metrics, len(result.paper.windows)


def _time_compare(client, repeats: int):
    import gradedge as ge
    from gradedge.experiments.run_config import RunConfig
    from gradedge.experiments.tools.compare import compare_scene

    names = sorted({name for name, _ in ge.available_detectors()})
    config = RunConfig().replace(experiment={"scene": "small"})
    best, rows = None, None
    for _ in range(repeats):
        t = time.perf_counter()
        result = compare_scene(config, names, client=client)
        s = time.perf_counter() - t
        best = s if best is None else min(best, s)
        rows = [{k: v for k, v in r.items() if k != "ms_per_scan"} for r in result.rows]
    return best, rows, len(result.rows)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", default=str(FR079))
    ap.add_argument("--max-windows", type=int, default=None, help="stop after this many windows (default: all)")
    ap.add_argument("--compare", action="store_true", help="also time compare on small")
    ap.add_argument("--repeats", type=int, default=1, help="runs per setting; the fastest is printed")
    args = ap.parse_args()
    from gradedge.experiments.run_config import RunConfig

    config = RunConfig(log=str(Path(args.log).resolve())).replace(windows={"max_windows": args.max_windows})
    print(f"load average before: {_load()} on {os.cpu_count()} cores; GRADEDGE_THREADS=1 (one core a worker)")
    jobs = [("repeatability --log " + Path(args.log).name, "windows", lambda c: _time_log(config, c, args.repeats))]
    if args.compare:
        jobs.append(("compare --scene small (every detector)", "runs", lambda c: _time_compare(c, args.repeats)))
    for label, unit, job in jobs:
        print(f"{label}:")
        times, reference = {}, None
        for workers in (0, 1, 2):
            t0 = time.perf_counter()
            with open_client(workers) as client:
                t1 = time.perf_counter()
                if client is not None:
                    client.run(_warm_up)
                _warm_up()
                t2 = time.perf_counter()
                cpu = _cpu(client)
                seconds, numbers, n = job(client)
                cpu = [b - a for a, b in zip(cpu, _cpu(client))]
            if reference is None:
                reference = numbers
            same = "same numbers" if numbers == reference else "NUMBERS DIFFER from in-process"
            times[workers] = seconds
            name = "in-process" if workers == 0 else f"{workers} worker{'s' if workers > 1 else ''}"
            start = f"; cluster start-up {t1 - t0:.1f} s + imports {t2 - t1:.1f} s" if workers else ""
            used = f"CPU {cpu[0]:.1f} s here" + (f", {cpu[1]:.1f} s in the workers" if workers else "")
            print(f"  {name:11s} {seconds:6.2f} s  {n / seconds:6.2f} {unit}/s  ({used}; {same}{start})")
        print(f"  2 workers / 1 worker: {times[1] / times[2]:.2f}x the throughput")
    print(f"load average after: {_load()}")


if __name__ == "__main__":
    main()
