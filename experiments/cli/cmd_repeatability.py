"""``gradedge repeatability``: the multi-position repeatability experiment (Section 5) on a scene or a log.

Runs :func:`gradedge.experiments.pipeline.scene_run.run_repeatability` on a scene, or
:func:`gradedge.experiments.pipeline.log_run.run_log_repeatability` on a log (``--log``),
writes the results folder and prints the summary.
"""

from __future__ import annotations

import logging
from pathlib import Path

from gradedge.experiments.cli.cli_helpers import detector_sets, echo, fmt, log_arguments, log_progress, progress_bar, \
    read_options, set_argument

__all__ = ["add_parser", "cmd_repeatability_log", "cmd_repeatability"]


def _summary(metrics) -> str:
    from gradedge.experiments.scoring.metrics import summary_table

    lines = [
        f"scene {metrics['scene']}, detector {metrics['detector']} {metrics['detector_config']}, "
        f"features on the {metrics['features_config']['side']} side, gaps {'counted' if metrics['features_config']['gaps'] else 'ignored'}",
        f"features per pose: {metrics['features_per_pose']} "
        f"(free edges {metrics['free_features_per_pose']}, detected {metrics['gradient_features_per_pose']})",
        "",
        summary_table(metrics),
        "",
    ]
    t = metrics["truth"]
    lines.append(f"truth (within {t['tolerance_m']} m): precision {fmt(t['precision'])}, recall {fmt(t['recall'])}, "
                 f"f1 {fmt(t['f1'])}")
    for key, sub in t["by_label"].items():
        lines.append(f"  {key:17s} precision {fmt(sub['precision'])} recall {fmt(sub['recall'])}")
    g = metrics["repeated_groups_at_true_discontinuities"]["all_poses"]
    lines.append(f"all-pose groups at a true view-independent edge: {g['real']} of {g['groups']}")
    if metrics["scene"] == "paper_outdoor":  # the paper's Section 5 scene, and only it
        lines.append("(the paper reports 18 features found from all five positions within 1 m)")
    return "\n".join(lines)


def cmd_repeatability_log(args) -> int:
    from gradedge.experiments.viz.figure_output import RUN_DPI, FigureOptions, figure_options
    from gradedge.experiments.pipeline.log_output import summary, write_log_repeatability
    from gradedge.experiments.pipeline.log_run import run_log_repeatability
    from gradedge.experiments.sources.log_config import load_log_config
    from gradedge.experiments.results import RunDir

    if args.scene is not None:
        raise ValueError("--scene and --log exclude each other: a log brings its own scans")
    base = load_log_config(args.config, detector_sets(args))
    overrides = {"seed": args.seed, "radius": args.radius}
    run = base.replace(log=args.log, experiment=overrides,
                       windows={"spacing": args.spacing, "window": args.window, "stride": args.stride,
                                "max_windows": args.max_windows})
    import dataclasses

    run = dataclasses.replace(run, read=read_options(args, run.read))
    options = figure_options(args, FigureOptions(dpi=RUN_DPI))  # checked before any computation
    with RunDir(args.out, f"{Path(args.log).stem}_{run.experiment.detector.name}") as run_dir:
        with log_progress("repeatability", args.quiet) as step:
            result = run_log_repeatability(args.log, run, variants=args.variants, progress=step)
        metrics = write_log_repeatability(result, run_dir.path, figures=not args.no_figures, figure_options=options)
    echo(summary(metrics))
    echo(f"\nresults: {run_dir.final}")
    return 0


def cmd_repeatability(args) -> int:
    if args.log is not None:
        return cmd_repeatability_log(args)
    used = [f"--{k.replace('_', '-')}" for k in ("spacing", "window", "stride", "max_windows", "range_sigma", "topic",
                                                   "pose_topic")
            if getattr(args, k) is not None] + (["--lenient"] if args.lenient else [])
    if used:
        raise ValueError(f"{', '.join(used)} only apply to real logs (--log LOG)")
    from gradedge.experiments.config import ConfigError, load_config
    from gradedge.experiments.pipeline.scene_run import run_repeatability
    from gradedge.experiments.results import RunDir, write_repeatability

    overrides = {"scene": args.scene, "seed": args.seed, "radius": args.radius}
    from gradedge.experiments.viz.figure_jobs import RepeatabilityFigures, figure_pool
    from gradedge.experiments.viz.figure_output import RUN_DPI, FigureOptions, figure_options

    options = figure_options(args, FigureOptions(dpi=RUN_DPI))  # checked before any computation
    # The figure workers start first: they import matplotlib while this process imports
    # the simulator (load_config's ladar table) and simulates (gradedge.experiments.viz.figure_jobs).
    with figure_pool(0 if args.no_figures else None) as pool:
        config = load_config(args.config, detector_sets(args), **overrides)
        try:  # the scene's resolved path and content, as saved; refused when no longer what a saved config ran
            config = config.pinned()
        except ConfigError as exc:
            raise (ConfigError(str(exc), file=args.config) if exc.file is None and args.config else exc) from None
        import gradedge.scenes as scenes

        scene = scenes.load(config.scene)
        logging.getLogger("gradedge").debug(f"config and scene {scene.name!r} loaded (the simulator imported)")
        with RunDir(args.out, f"{scene.name}_{config.detector.name}") as run_dir, \
                RepeatabilityFigures(run_dir.path, options, pool) as figures:
            with progress_bar(len(scene.poses) + 3, "repeatability", args.quiet) as step:
                result = run_repeatability(config, scene=scene, progress=step,
                                           listener=None if args.no_figures else figures)
            metrics = write_repeatability(result, run_dir.path, figures=not args.no_figures, figure_options=options,
                                          figure_jobs=figures)
    echo(_summary(metrics))
    echo(f"\nresults: {run_dir.final}")
    return 0


def add_parser(subparsers):
    """Register ``gradedge repeatability [--scene S | --log LOG] ...``."""
    p = subparsers.add_parser("repeatability", help="the multi-position repeatability experiment (Section 5)")
    p.add_argument("--scene", help="scene name or file (default from config: paper_outdoor)")
    p.add_argument("--config", help="experiment config TOML (see `gradedge config dump`)")
    set_argument(p)
    p.add_argument("--detector", help="detector name: gradient, unscented, planar, ... (gradedge list detectors), "
                   "or module:Class for one's own (docs/plugins.md)")
    p.add_argument("--radius", type=float, help="association radius in m (default 1.0, footnote 5)")
    p.add_argument("--seed", type=int, help="random seed (default 0)")
    p.add_argument("--out", default="results", help="results folder (default results/)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    from gradedge.experiments.viz.figure_output import RUN_DPI, add_figure_arguments

    add_figure_arguments(p, default_dpi=RUN_DPI)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    g = p.add_argument_group("real logs", "run on a CARMEN log or ROS bag instead of a scene")
    g.add_argument("--log", help="CARMEN log or ROS bag with poses")
    g.add_argument("--spacing", type=float, help="least travel between the scans of a window in m (default 1.0)")
    g.add_argument("--window", type=int, help="scans per window (default 5)")
    g.add_argument("--stride", type=int, help="chain scans between window starts (default = window: no overlap)")
    g.add_argument("--max-windows", type=int, help="stop after this many windows")
    g.add_argument("--variants", action="store_true", help="also score the far-side and gradient-only placements "
                   "(as simulated runs always do; doubles the run time)")
    log_arguments(g)
    p.set_defaults(func=cmd_repeatability)
    return p
