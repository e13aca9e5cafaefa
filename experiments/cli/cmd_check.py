"""``gradedge check``: a complete run's metrics.json against a golden file; exit 1 on a regression.

Calls :func:`gradedge.experiments.tools.check.check` (or ``--update``:
:func:`~gradedge.experiments.tools.check.update_golden`) and prints the table.
"""

from __future__ import annotations

from gradedge.experiments.cli.cli_helpers import echo

__all__ = ["add_parser", "cmd_check"]


def cmd_check(args) -> int:
    from gradedge.experiments.tools.check import check, format_table, load_metrics, update_golden

    metrics = load_metrics(args.run_dir)
    if args.update:
        path, left_out = update_golden(metrics, args.golden)
        echo(f"golden {path} blessed from {args.run_dir}"
              + (f" (left out, no number in this run: {', '.join(left_out)})" if left_out else ""))
        return 0
    rows = check(metrics, args.golden)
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
    """Register ``gradedge check RUN_DIR --golden FILE``."""
    p = subparsers.add_parser("check", help="compare a run's metrics.json with a golden file; exit 1 on a regression")
    p.add_argument("run_dir", help="a complete results folder (or its metrics.json): its run.json has "
                   "\"complete\": true")
    p.add_argument("--golden", required=True, help="golden TOML file (see experiments/golden/)")
    p.add_argument("--update", action="store_true", help="write or refresh the golden file from this run")
    p.set_defaults(func=cmd_check)
    return p
