"""``gradedge check``: a run against a golden file, the regression test of a CI step; exit 1 on a regression.

``gradedge check --golden FILE`` runs the experiment the golden records and checks it;
``gradedge check RUN --golden FILE`` checks a saved run, refused in one line when it is
not the golden's experiment (:func:`gradedge.experiments.tools.check.same_experiment`).
``--update`` blesses the golden from the run (:func:`~gradedge.experiments.tools.check.update_golden`); a saved
run of another experiment than an existing golden's is refused (its tolerances are that experiment's).
"""

from __future__ import annotations

from pathlib import Path

from gradedge.experiments.cli.cli_helpers import echo

__all__ = ["add_parser", "cmd_check"]


def _run_golden(args):
    """The metrics and config tables of the golden's experiment, run now."""
    from gradedge.experiments.cli.cmd_repeatability import run_with_progress
    from gradedge.experiments.tools.check import golden_run_config

    result = run_with_progress(golden_run_config(args.golden, log=args.log), "check", args.quiet)
    import json

    from gradedge.experiments.results import json_ready

    # as a saved run's metrics.json reads back (numpy numbers, NaN as null)
    return json.loads(json.dumps(json_ready(result.metrics()))), result.run_config.to_dict()


def cmd_check(args) -> int:
    from gradedge.experiments.tools.check import check, format_table, load_metrics, load_run_tables, \
        same_experiment, update_golden

    if args.run_dir is None:
        if not Path(args.golden).exists():  # nothing to run: a new golden is blessed from a saved run
            raise ValueError(f"--golden {args.golden}: no such golden file; a new one is blessed from a run: "
                             f"gradedge check RUN_DIR --golden {args.golden} --update")
        metrics, tables = _run_golden(args)
        where = "the golden's experiment, run now"
    else:
        if args.log is not None:
            raise ValueError("--log is for running the golden's experiment (without RUN_DIR)")
        metrics, tables = load_metrics(args.run_dir), load_run_tables(args.run_dir)
        # the folder itself, not the link: after an interrupted run, results/latest is the run before
        where = str(Path(args.run_dir).resolve())
    if args.update:
        if args.run_dir is not None and tables is not None and Path(args.golden).is_file():
            same_experiment(tables, metrics, args.golden, blessing=True)  # its tolerances are that experiment's
        path, left_out = update_golden(metrics, args.golden, run_tables=tables)
        echo(f"golden {path} blessed from {where}"
             + (f" (left out, no number in this run: {', '.join(left_out)})" if left_out else ""))
        return 0
    if tables is not None:
        same_experiment(tables, metrics, args.golden)
    rows = check(metrics, args.golden)
    echo(f"{where} against {args.golden}:\n")
    echo(format_table(rows))
    bad = [r.metric for r in rows if not r.holds]
    better = [r.metric for r in rows if r.verdict == "improved"]
    if bad:
        echo(f"\n{len(bad)} regression(s): {', '.join(bad)}")
        return 1
    echo(f"\nall {len(rows)} metrics hold" + (f"; improved: {', '.join(better)} (bless with --update)"
                                              if better else ""))
    return 0


def add_parser(subparsers):
    """Register ``gradedge check [RUN_DIR] --golden FILE``."""
    p = subparsers.add_parser("check", help="run the experiment a golden file records (or take a saved run) and "
                              "compare its metrics; exit 1 on a regression")
    p.add_argument("run_dir", nargs="?", help="a complete results folder (or its metrics.json): its run.json has "
                   "\"complete\": true; omitted: run the golden's experiment now")
    p.add_argument("--golden", required=True, help="golden TOML file (see experiments/golden/)")
    p.add_argument("--update", action="store_true", help="write or refresh the golden file from this run")
    p.add_argument("--log", help="the log of a golden blessed on a log, where it is not at its recorded path")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_check)
    return p
