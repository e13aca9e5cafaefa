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

    if args.dashboard is not None and args.scheduler is not None:
        raise ValueError("--dashboard is for the local cluster of --workers; a --scheduler serves its own")
    if args.scheduler is None and args.workers > 0:  # before the folder is made (the cluster starts after)
        from gradedge.experiments.cpus import check_local_processes

        check_local_processes(args.workers)
    if args.spec is not None and args.grid:
        raise ValueError("a spec file and --grid exclude each other: put the grid in the file, or give no file")
    if args.spec is None and not args.grid:
        raise ValueError("give a sweep spec file, or a grid: --grid KEY=V1,V2,... (with --scene S or --log LOG)")
    if args.spec is None:
        from gradedge.experiments.tools.sweep.spec import grid_spec

        spec = grid_spec(args.grid, scene=args.scene, sensor=args.sensor, log=args.log, seeds=args.seeds,
                         sets=args.set)
    else:
        if any(getattr(args, k) for k in ("scene", "sensor", "log", "seeds")) or args.set:
            raise ValueError("--scene, --sensor, --log, --seeds and --set go with --grid; a spec file names them in "
                             "[sweep]")
        spec = load_spec(args.spec)
    security = None
    if args.security is not None:
        from gradedge.experiments.tools.sweep.cluster import load_security

        security = load_security(args.security)
    stem = Path(args.spec).stem if args.spec else "grid_" + "_".join(g.partition("=")[0].split(".")[-1]
                                                                    for g in args.grid)
    out = Path(args.out) if args.out else Path("results") / f"sweep_{stem}"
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
        # the cluster starts once the folder is locked and checked (run_sweep's connect)
        result = run_sweep(spec, out, progress=step, on_start=on_start, retry_errors=args.retry_errors,
                           fresh=args.fresh, notify=print, figures=not args.no_figures,
                           connect=lambda: open_client(args.workers, args.scheduler, security=security,
                                                       dashboard=args.dashboard, worker_log=out / "workers.log"))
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
        from gradedge.experiments.tools.sweep.summary import ties

        tied = ties(result.summary, result.best)
        if tied:
            echo(f"tied with {len(tied)} other point(s) at {m['mean']:.4g} (the first in the spec's order is "
                 f"best.toml): " + "; ".join(_format_point(e["point"]) for e in tied[:5])
                 + (" ..." if len(tied) > 5 else ""))
    return 0


def add_parser(subparsers):
    """Register ``gradedge sweep SPEC [--out DIR] [--fresh] [--workers N | --scheduler ADDRESS] [--security FILE]
    [--dashboard ADDRESS] [--retry-errors] [--no-figures] [--quiet]``."""
    p = subparsers.add_parser("sweep", help="grid, random or Optuna search over config keys, on Dask "
                                            "(see docs/sweep.md)")
    p.add_argument("spec", nargs="?", help="sweep spec TOML ([sweep] with [sweep.grid], [sweep.random] or "
                   "[sweep.optuna]); or none, and a grid from the flags below")
    g = p.add_argument_group("a grid from the command line", "instead of a spec file: gradedge sweep --scene "
                             "built_up --grid detector.gate=9,16,25")
    g.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="a swept key and its values (repeatable: the product of every --grid)")
    g.add_argument("--scene", help="the scene every trial runs on")
    g.add_argument("--sensor", help="a multi-beam sensor preset: every trial 3-D")
    g.add_argument("--log", help="a log every trial runs on")
    g.add_argument("--seeds", help="comma-separated seeds every point runs at (default 0)")
    g.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a config key of every trial")
    p.add_argument("--out", help="the sweep's folder; rerunning into it runs only the missing trials "
                                 "(default results/sweep_<spec name>)")
    p.add_argument("--fresh", action="store_true", help="start over: remove what an earlier sweep wrote into --out")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=2,
                   help="local Dask worker processes (default 2); 0 runs in this process without Dask")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler, tcp://host:port (tls://host:port with --security)")
    p.add_argument("--security", metavar="FILE",
                   help="TOML file with a [security] table of distributed.Security fields (TLS certificates): "
                        "without it Dask's traffic is unencrypted, unauthenticated pickle (see docs/sweep.md)")
    p.add_argument("--dashboard", metavar="ADDRESS",
                   help="serve the local cluster's Dask dashboard on ADDRESS, such as 127.0.0.1:8787 "
                        "(default: no HTTP port at all)")
    p.add_argument("--retry-errors", action="store_true", help="also rerun the trials recorded as errors")
    p.add_argument("--no-figures", action="store_true",
                   help="skip the summary plots (<metric>.png; an earlier sweep's are removed, as they would be stale)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)
    return p
