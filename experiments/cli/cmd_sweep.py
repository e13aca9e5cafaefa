"""``gradedge sweep SPEC``: grid, random or Optuna search over config keys, on Dask.

Calls :func:`gradedge.experiments.tools.sweep.runner.run_sweep` on the spec
(:func:`~gradedge.experiments.tools.sweep.spec.load_spec`) and prints the best point.
"""

from __future__ import annotations

import sys
from pathlib import Path

from gradedge.experiments.cli.cli_helpers import echo

__all__ = ["add_parser", "cmd_sweep"]


def _format_point(point) -> str:
    from gradedge.experiments.tools.sweep.summary import format_cell

    return ", ".join(f"{k}={format_cell(v)}" for k, v in point)


def cmd_sweep(args) -> int:
    """``gradedge sweep SPEC``: run the sweep, print where its results are and the best point."""
    from gradedge.experiments.tools.sweep.runner import open_client, run_sweep
    from gradedge.experiments.tools.sweep.spec import load_spec

    spec = load_spec(args.spec)
    out = Path(args.out) if args.out else Path("results") / f"sweep_{Path(args.spec).stem}"
    bar = None

    def on_start(n_done, n_to_run):
        nonlocal bar
        echo(f"{n_done} done, {n_to_run} to run -> {out}", flush=True)
        if not args.quiet and n_to_run:
            from tqdm import tqdm

            bar = tqdm(total=n_to_run, desc="sweep", unit="trial", file=sys.stderr, leave=False)

    def step(n):
        if bar is not None:
            bar.update(n)

    try:
        with open_client(args.workers, args.scheduler) as client:
            result = run_sweep(spec, out, client=client, progress=step, on_start=on_start,
                               retry_errors=args.retry_errors)
    finally:
        if bar is not None:
            bar.close()
    echo(f"{len(result.trials)} trials ({result.n_run} run now, {result.n_errors} errors) in "
          f"{result.timings['run_s']:.1f} s: {out / 'trials.csv'}, {out / 'summary.csv'}")
    if result.best is None:
        echo(f"no point has a value of {spec.objective}: no best.toml")
    else:
        m = result.best["metrics"]["objective"]
        std = f" ± {m['std']:.3g}" if m["std"] is not None else ""
        echo(f"best by {spec.objective} ({spec.direction}): {_format_point(result.best['point'])}: "
              f"{m['mean']:.4g}{std} over {m['count']} seed(s) -> {result.files['best']}")
    return 0


def add_parser(subparsers):
    """Register ``gradedge sweep SPEC [--out DIR] [--workers N | --scheduler ADDRESS] [--quiet]``."""
    p = subparsers.add_parser("sweep", help="grid, random or Optuna search over config keys, on Dask "
                                            "(see docs/sweep.md)")
    p.add_argument("spec", help="sweep spec TOML ([sweep] with [sweep.grid], [sweep.random] or [sweep.optuna])")
    p.add_argument("--out", help="the sweep's folder; rerunning into it runs only the missing trials "
                                 "(default results/sweep_<spec name>)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=2,
                   help="local Dask worker processes (default 2); 0 runs in this process without Dask")
    g.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler, tcp://host:port")
    p.add_argument("--retry-errors", action="store_true", help="also rerun the trials recorded as errors")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)
    return p
