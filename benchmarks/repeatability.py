"""End-to-end times of the harness's jobs.  Prints; asserts nothing.

    python benchmarks/repeatability.py [--runs 7] [--repeats 3] [--log ../shared/data/fr079/fr079.log] [--no-log]

1. The default run as a user starts it (``gradedge repeatability``, paper_outdoor,
   200 chance draws, four figures at 150 dpi), in ``--runs`` fresh processes: wall time
   to the process's exit, imports included, min / median / max; the same with
   ``--no-figures`` and with the figures drawn in the main process
   (``GRADEDGE_FIGURE_WORKERS=0``); the load average before and after; the timeline of
   the median default run (when each of its ``-v`` lines arrived); and in process, per
   stage, best of ``--repeats``.
2. ms per scan of every detector on the default run's five scans (``detect_scan``
   alone, best of ``--repeats``).
3. The real log (fr079, skipped if absent): ``gradedge repeatability --log`` and
   ``gradedge compare --log`` (every detector), wall and CPU time of the process.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# benchmarks/sim.py would shadow the sim package: drop this folder from the path.
HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]

import gradedge as ge  # noqa: E402
from gradedge.experiments.pipeline.experiment import run_experiment, shared_windows  # noqa: E402
from gradedge.experiments.pipeline.output import write_result  # noqa: E402
from gradedge.experiments.results import RunDir  # noqa: E402
from gradedge.experiments.run_config import RunConfig  # noqa: E402

GRADEDGE = Path(sys.executable).with_name("gradedge")
FR079 = HERE.parents[1] / "shared" / "data" / "fr079" / "fr079.log"


def _timeline(argv, env=None) -> tuple[float, list]:
    """(wall s to the exit of one fresh ``gradedge`` process, [(s since start, stderr line)]).

    The lines are stamped as they arrive (stderr is line-buffered); the wall time is
    the main process's, not that of its figure workers' forkserver, which holds stderr
    open a little longer.
    """
    import threading

    lines = []
    t0 = time.perf_counter()
    proc = subprocess.Popen([str(GRADEDGE), *argv], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=None if env is None else {**os.environ, **env})

    def read():
        for line in proc.stderr:
            lines.append((time.perf_counter() - t0, line.rstrip("\n")))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    code = proc.wait()
    wall = time.perf_counter() - t0
    reader.join(timeout=5)
    if code != 0:
        raise RuntimeError(f"gradedge {' '.join(argv)} exited with {code}: {lines[-3:]}")
    return wall, lines


def _spread(walls) -> str:
    walls = sorted(walls)
    return (f"min {walls[0]:.2f} s, median {walls[len(walls) // 2]:.2f} s, max {walls[-1]:.2f} s "
            f"({len(walls)} runs)")


def _process(argv) -> tuple[float, float]:
    """(wall s, CPU s of the child) of one ``gradedge`` command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([str(GRADEDGE), *argv], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--runs", type=int, default=7, help="fresh processes per variant of the default run")
    ap.add_argument("--log", type=Path, default=FR079)
    ap.add_argument("--no-log", action="store_true", help="skip the real-log timings")
    args = ap.parse_args()
    print(f"kernel: {ge.KERNEL}; 2-core machine timings vary ±30 % with load (load average "
          f"{os.getloadavg()[0]:.1f})")

    variants = (("gradedge repeatability (default: four figures at 150 dpi, drawn in worker processes)", [], None),
                ("  --no-figures", ["--no-figures"], None),
                ("  GRADEDGE_FIGURE_WORKERS=0 (figures drawn in the main process)", [], {"GRADEDGE_FIGURE_WORKERS": "0"}))
    print(f"1. the default run, {args.runs} fresh processes each, wall time to exit "
          f"(load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} before):")
    timelines = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (label, extra, env) in enumerate(variants):
            # no --quiet: the default run draws its progress bar (tqdm) too
            runs = [_timeline(["-v", "repeatability", "--out", tmp, *extra], env) for _ in range(args.runs)]
            print(f"   {label}: {_spread([w for w, _ in runs])}")
            if k == 0:
                timelines = sorted(runs, key=lambda r: r[0])
    print(f"   load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    wall, lines = timelines[len(timelines) // 2]
    print(f"   timeline of the median default run ({wall:.2f} s), s since start as its -v lines arrived:")
    for t, line in lines:
        if "gradedge: " in line:  # after the progress bar's carriage returns, if any
            print(f"   {t:6.3f}  {line[line.index('gradedge: '):].removeprefix('gradedge: debug: ')}")
    print(f"   {wall:6.3f}  (process exited)")
    print("   in process, per stage (figures drawn in this process), best of "
          f"{args.repeats}:")
    best = None
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        result = run_experiment(RunConfig())
        t_run = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as tmp:
            t1 = time.perf_counter()
            with RunDir(tmp, "bench") as run:  # as the CLI writes: temp folder, fsync, rename
                write_result(result, run.path, figures=True)
            t_write = time.perf_counter() - t1
        row = dict(result.paper.timings, write_and_figures_s=t_write, total_in_process_s=time.perf_counter() - t0)
        if best is None or row["total_in_process_s"] < best["total_in_process_s"]:
            best = row
    for k, v in best.items():
        print(f"   {k:22s} {v:7.3f} s")
    m = result.metrics()
    print(f"   gain at 1 m {m['gain_all']} (chance {m['chance_gain_all']:.2f}), all-pose groups {m['repeated_all']}")

    windows, _ = shared_windows(RunConfig())
    scans = [f.rings[0] for f in windows[0].frames]
    n = sum(len(s) for s in scans)
    print(f"2. ms per scan ({len(scans)} scans of {n // len(scans)} samples, detect_scan, best of {args.repeats}):")
    for name in sorted(ge.DETECTORS):
        times = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            for s in scans:
                ge.detect_scan(s, detector=name)
            times.append(time.perf_counter() - t0)
        t = min(times)
        print(f"   {name:12s} {1000 * t / len(scans):8.2f} ms/scan  {n / t / 1e6:7.3f} M samples/s")

    if args.no_log or not args.log.is_file():
        print("3. real log: skipped" + ("" if args.no_log else f" ({args.log} not found)"))
        return
    with tempfile.TemporaryDirectory() as tmp:
        wall, cpu = _process(["repeatability", "--log", str(args.log), "--quiet", "--out", tmp])
        print(f"3. gradedge repeatability --log {args.log.name}: {wall:.1f} s wall, {cpu:.1f} s CPU")
        wall, cpu = _process(["compare", "--log", str(args.log), "--quiet", "--out", tmp])
        print(f"   gradedge compare --log {args.log.name} (every detector): {wall:.1f} s wall, {cpu:.1f} s CPU")


if __name__ == "__main__":
    main()
