"""``gradedge report RUN [RUN ...]``: saved runs side by side (:mod:`gradedge.experiments.tools.report`).

Prints the table of headlines and differences, and writes ``report.md`` and a
self-contained ``report.html`` into ``--out``'s folder.
"""

from __future__ import annotations

from pathlib import Path

from gradedge.experiments.cli.cli_helpers import echo

__all__ = ["add_parser", "cmd_report"]


def cmd_report(args) -> int:
    from gradedge.experiments.results import RunDir
    from gradedge.experiments.tools.report import comparison, load_run, report_text, write_report

    runs = [load_run(p) for p in args.runs]
    seen = {}
    for given, r in zip(args.runs, runs):  # the same folder twice would be compared with itself
        folder = Path(r.path).resolve()
        if folder in seen:
            raise ValueError(f"{given}: the same run as {seen[folder]} ({folder}); give each run once")
        seen[folder] = given
    pairs = comparison(runs)
    with RunDir(args.out, "report" if len(runs) > 1 else f"report_{runs[0].name}", kind="report") as run_dir:
        write_report(runs, pairs, run_dir.path)
    echo(report_text(runs, pairs))
    echo(f"\nreport: {run_dir.final / 'report.html'}")
    return 0


def add_parser(subparsers):
    """Register ``gradedge report RUN [RUN ...]``."""
    p = subparsers.add_parser("report", help="saved runs side by side: headline table, significant differences, "
                              "plots; report.md and a self-contained report.html")
    p.add_argument("runs", nargs="+", metavar="RUN", help="complete results folders (or their metrics.json)")
    p.add_argument("--out", default="results", help="where the report's folder goes (default results/)")
    p.set_defaults(func=cmd_report)
    return p
