"""``gradedge compare``: every detector on the same scans, one table.

Runs :func:`gradedge.experiments.tools.compare.compare_scene` (a scene, 2-D or with
``--sensor`` 3-D) or :func:`~gradedge.experiments.tools.compare.compare_log` and prints its
table; the config is read as ``gradedge repeatability`` reads it.  ``--scheduler ADDRESS``
(or, on a scene, ``--workers N``: a local cluster) runs the detectors on a Dask cluster,
one task each, with the same table.
"""

from __future__ import annotations

from pathlib import Path

import argparse

from gradedge.experiments.cli.cli_helpers import cluster_arguments, cluster_client, echo, log_arguments, progress_bar, \
    set_argument
from gradedge.experiments.cli.cmd_repeatability import run_config_of
from gradedge.experiments.run_config import LEVEL_SENSORS

__all__ = ["add_parser", "cmd_compare"]


def cmd_compare(args) -> int:
    import gradedge as ge
    from gradedge.experiments.config import ConfigError
    from gradedge.experiments.tools.compare import (check_detectors, compare_log, compare_scene, split_detector_sets,
                                                    write_compare)
    from gradedge.experiments.results import RunDir

    saved = _saved_compare(args.config)
    if args.detectors is None:  # a compare's saved config names its detectors; else all of them
        args.detectors = ",".join(saved["detectors"]) if saved.get("detectors") else "all"
    names = (sorted({name for name, _ in ge.available_detectors()}) if args.detectors == "all"
             else [d.strip() for d in args.detectors.split(",") if d.strip()])
    if not names:
        known = ", ".join(sorted({name for name, _ in ge.available_detectors()}))
        raise ConfigError(f"--detectors {args.detectors[:80]!r} names no detectors: expected all or comma-separated "
                          f"names of {known}")
    twice = sorted({d for d in names if names.count(d) > 1})
    if twice:
        raise ConfigError(f"--detectors {args.detectors[:80]!r}: {', '.join(twice)} named more than once; expected "
                          f"each detector once")
    # --set <name>.KEY=VALUE sets one detector's table; the rest is the shared config
    # the saved sets of the detectors compared now (a name may hold dots: module:Class), then --set's
    own_saved = [t for t in saved.get("sets", ()) if any(t.startswith(f"{n}.") for n in names)]
    shared_sets, detector_sets = split_detector_sets(names, [*own_saved, *(args.set or ())])
    if args.log is None and args.config is None and (args.spacing is not None or args.max_windows is not None):
        raise ValueError("--spacing and --max-windows only apply to real logs (--log LOG)")
    config = run_config_of(argparse.Namespace(**{**vars(args), "set": shared_sets, "detector": None, "radius": None,
                                                 "window": None, "stride": None}))
    if config.kind != "log" and (args.spacing is not None or args.max_windows is not None):
        raise ValueError("--spacing and --max-windows only apply to real logs (--log LOG, or the --config of a log "
                         "run)")
    from gradedge.experiments.viz.figure_output import RUN_DPI, FigureOptions, figure_options

    options = figure_options(args, FigureOptions(dpi=RUN_DPI))
    name = Path(config.log).stem if config.kind == "log" else None  # a scene's name, known once it is loaded
    # a log's --workers: processes of this machine (no Dask); a scene's: a local Dask cluster
    check_detectors(config.experiment, names, detector_sets)  # before the folder is made
    local = config.kind == "log" and args.scheduler is None
    if local and args.workers is not None:  # before the folder is made (compare_log checks again)
        from gradedge.experiments.cpus import check_local_processes

        if args.workers < 1:
            raise ValueError(f"--workers must be >= 1 on a log, got {args.workers}")
        check_local_processes(args.workers)
    with cluster_client(args, workers=0 if local else None) as client, \
            RunDir(args.out, f"compare_{name or 'scene'}", kind="compare") as run_dir:
        with progress_bar(len(names), "compare", args.quiet) as step:
            if config.kind == "log":
                result = compare_log(config, names, progress=step, workers=args.workers, detector_sets=detector_sets,
                                     client=client)
            else:
                result = compare_scene(config, names, progress=step, detector_sets=detector_sets, client=client)
                run_dir.name = f"compare_{result.source}" + ("_3d" if config.kind == "scene3d" else "")
        own = [f"{n}.{t.removeprefix('detector.')}" for n, texts in detector_sets.items() for t in texts]
        write_compare(result, run_dir.path, config={**config.to_dict(), "compare": {"detectors": names, "sets": own}},
                      figure_options=options)
    echo(result.markdown())
    echo(f"\nresults: {run_dir.final}")
    return 0


def _saved_compare(path) -> dict:
    """The ``[compare]`` table of a compare's saved ``config.toml`` (its detectors and each
    one's own ``--set NAME.KEY=VALUE``), or {} (another config, or none)."""
    if path is None:
        return {}
    from gradedge.experiments.config import read_toml

    from gradedge.experiments.run_config import compare_table

    return compare_table(read_toml(path), str(path))


def add_parser(subparsers):
    """Register ``gradedge compare``."""
    p = subparsers.add_parser("compare", help="every detector on the same scans, one table (a scene, 2-D or 3-D, "
                              "or a log)")
    p.add_argument("--scene", help="scene name or file (default from config: paper_outdoor)")
    p.add_argument("--sensor", metavar="PRESET",
                   help=f"a multi-beam sensor preset ({', '.join(LEVEL_SENSORS)}): compare in 3-D")
    p.add_argument("--config", help="run config TOML (a saved config.toml too)")
    set_argument(p, extra=" On compare, --set NAME.KEY=VALUE sets one compared detector's key "
                 "(--set planar.gate=3, --set gradient.params.X=1); a bare detector.KEY only when one is compared.")
    p.add_argument("--detectors", help="comma-separated detector names or module:Class, or all (default: those of "
                   "a compare's --config, else the built-ins and installed plugins)")
    p.add_argument("--seed", type=int, help="random seed (default 0)")
    p.add_argument("--out", default="results", help="results folder (default results/)")
    from gradedge.experiments.viz.figure_output import RUN_DPI, add_figure_arguments

    add_figure_arguments(p, default_dpi=RUN_DPI)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    g = p.add_argument_group("real logs")
    g.add_argument("--log", help="CARMEN log or ROS bag with poses")
    g.add_argument("--spacing", type=float, help="least travel between the scans of a window in m (default 1.0)")
    g.add_argument("--max-windows", type=int, help="stop after this many windows")
    log_arguments(g)
    p.add_argument("--workers", type=int, metavar="N",
                   help="processes running the detectors: on a log N processes of this machine (default: one per "
                        "core), on a scene a local Dask cluster of N (default: none, all here)")
    cluster_arguments(p, workers=False)
    p.set_defaults(func=cmd_compare)
    return p
