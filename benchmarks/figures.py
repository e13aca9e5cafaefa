"""Time to draw and write the figures, by format and dpi.  Prints; asserts nothing.

    python benchmarks/figures.py [--repeats 2]

1. ``gradedge figures``' Figs. 3-12: the data (simulation, detection, the five-pose
   experiment) once, then drawing and writing all ten figures in each format (PNG at
   150 and 300 dpi, PDF, SVG), best of ``--repeats``, with the files' total size.
2. The repeatability run's own four figures (``gradedge.experiments.viz.plots.save_repeatability_figures``,
   paper_outdoor, default config) in the same formats.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

# benchmarks/sim.py would shadow the sim package: drop this folder from the path.
HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]

from gradedge.experiments.viz import figures, figures_run  # noqa: E402
from gradedge.experiments.config import ExperimentConfig  # noqa: E402
from gradedge.experiments.viz.figure_output import FigureOptions  # noqa: E402
from gradedge.experiments.viz.plots import save_repeatability_figures  # noqa: E402
from gradedge.experiments.pipeline.scene_run import run_repeatability  # noqa: E402

CASES = (("png", 150), ("png", 300), ("pdf", 300), ("svg", 300))


def _best(fn, repeats):
    best = float("inf")
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args(argv)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")

    t0 = time.perf_counter()
    data = figures.figure_data(seed=0)
    print(f"\nFigs. 3-12: data {time.perf_counter() - t0:.2f} s")
    print(f"{'format':>8} {'dpi':>5} {'draw + write':>13} {'per figure':>11} {'size':>9}")
    with tempfile.TemporaryDirectory() as tmp:
        for fmt, dpi in CASES:
            out = Path(tmp) / f"{fmt}{dpi}"
            opts = FigureOptions(format=fmt, dpi=dpi)
            t, paths = _best(lambda: figures_run.make_figures(out, data=data, options=opts), args.repeats)
            size = sum(p.stat().st_size for p in paths if p.suffix == opts.suffix)
            print(f"{fmt:>8} {dpi:>5} {t:>11.2f} s {t / len(data):>9.2f} s {size / 1e6:>6.2f} MB")

    result = run_repeatability(ExperimentConfig())
    print("\nrepeatability's own figures (4), paper_outdoor")
    print(f"{'format':>8} {'dpi':>5} {'write':>9} {'size':>9}")
    with tempfile.TemporaryDirectory() as tmp:
        for fmt, dpi in CASES:
            opts = FigureOptions(format=fmt, dpi=dpi)
            t, paths = _best(lambda: save_repeatability_figures(result, Path(tmp), opts), args.repeats)
            size = sum(p.stat().st_size for p in paths)
            print(f"{fmt:>8} {dpi:>5} {t:>7.2f} s {size / 1e6:>6.2f} MB")


if __name__ == "__main__":
    main()
