"""``gradedge repeatability``: the multi-position repeatability experiment (Section 5) on any source.

``--scene S`` runs it on a simulated scene with the 2-D ladar of the config, ``--scene S
--sensor PRESET`` with a multi-beam sensor (a 3-D run), ``--log LOG`` on a CARMEN log or
a ROS bag.  Every source goes through
:func:`gradedge.experiments.pipeline.experiment.run_experiment`, and its results folder is
written by :func:`gradedge.experiments.pipeline.output.write_result`; the table printed is
:func:`gradedge.experiments.pipeline.summaries.summary`'s.  ``gradedge repeatability3d`` is
the same command with a sensor (default ``vlp16``) and scene ``outdoor_3d`` by default.
``--scheduler ADDRESS`` or ``--workers N`` score the windows on a Dask cluster
(:mod:`gradedge.experiments.pipeline.window_tasks`), with the same results.
"""

from __future__ import annotations

import logging
from pathlib import Path

from gradedge.experiments.cli.cli_helpers import cluster_arguments, cluster_client, detector_sets, echo, \
    log_arguments, log_progress, progress_bar, read_options, set_argument
from gradedge.experiments.run_config import LEVEL_SENSORS

__all__ = ["add_parser", "add_run_arguments", "run_config_of", "run_with_progress", "cmd_repeatability"]

#: Flags only a log run takes.
LOG_ONLY = ("spacing", "window", "stride", "max_windows", "range_sigma", "topic", "pose_topic")
#: Flags only a multi-beam (3-D) run takes, and the [sensor] key each sets.
SENSOR_FLAGS = {"sensor_height": "height", "backend": "backend"}


def run_config_of(args, *, default_scene: str | None = None, default_sensor: str | None = None):
    """The :class:`~gradedge.experiments.run_config.RunConfig` of a run command's flags: the
    ``--config`` file, then ``--detector`` and ``--set``, then the other flags."""
    import dataclasses

    from gradedge.experiments.config import ConfigError
    from gradedge.experiments.run_config import load_run_config

    log = getattr(args, "log", None)
    used = [f"--{k.replace('_', '-')}" for k in LOG_ONLY if getattr(args, k, None) is not None] \
        + (["--lenient"] if getattr(args, "lenient", False) else [])
    if used and log is None and args.config is None:
        raise ValueError(f"{', '.join(used)} only apply to real logs (--log LOG)")
    sets = detector_sets(args)
    sensor_sets = [f"sensor.{key}={getattr(args, flag)!r}".replace("'", '"') for flag, key in SENSOR_FLAGS.items()
                   if getattr(args, flag, None) is not None]
    if getattr(args, "gate", None) is not None:
        sets.append(f"detector.gate={args.gate!r}")
    if getattr(args, "draws", None) is not None:
        sets.append(f"experiment.chance_draws={args.draws}")
    scene, sensor = args.scene, getattr(args, "sensor", None)
    if log is None and args.config is None:
        scene = scene if scene is not None else default_scene
        sensor = sensor if sensor is not None else default_sensor
    if sensor_sets and (log is not None or (sensor is None and not _file_has_sensor(args.config))):
        raise ValueError("--sensor-height and --backend are for a multi-beam sensor (--sensor PRESET); "
                         + ("a log brings its own scans" if log is not None else "this run has the 2-D ladar"))
    if sensor is not None and log is None:  # the preset first: the sensor's other keys apply to it
        sets = [f"sensor.preset={sensor!r}".replace("'", '"')] + sets
        sensor = None
    given = [t.partition("=")[0].strip() for t in (getattr(args, "set", None) or [])]
    for flag, (table, key) in FLAG_KEYS.items():  # one value a key: then a refused one is the flag's or the --set's
        if getattr(args, flag[2:].replace("-", "_"), None) is not None and f"{table}.{key}" in given:
            raise ValueError(f"{flag} and --set {table}.{key} both set {table}.{key}: give one of them")
    try:
        config = load_run_config(args.config, sets + sensor_sets, scene=scene, log=log, sensor=sensor,
                                 seed=args.seed, radius=args.radius)
    except ConfigError as exc:
        raise _named_by_its_flag(exc, args) from None
    if default_sensor is not None and config.kind != "scene3d":  # repeatability3d, given a 2-D run's config
        raise ValueError(f"--config {args.config}: a 2-D run ([ladar], no [sensor]); repeatability3d runs a "
                         f"multi-beam sensor: add --sensor PRESET, or run it with gradedge repeatability")
    if used and config.kind != "log":  # a --config of a log run takes them (its [log] names the log)
        raise ValueError(f"{', '.join(used)} only apply to real logs (--log LOG, or the --config of a log run)")
    if config.kind == "log":
        config = config.replace(windows={"spacing": args.spacing, "window": getattr(args, "window", None),
                                         "stride": getattr(args, "stride", None), "max_windows": args.max_windows})
        config = dataclasses.replace(config, read=read_options(args, config.read, log=log or config.log))
    try:  # the scene's resolved path and content, as saved; refused when no longer what a saved config ran
        return config.pinned()
    except ConfigError as exc:
        raise (ConfigError(str(exc), file=args.config) if exc.file is None and args.config else exc) from None


#: The keys a run command's flags set through ``--set`` strings: a value they refuse is the
#: flag's, and is named so (not ``--set``, which the user may not have given).
FLAG_KEYS = {"--detector": ("detector", "name"), "--sensor": ("sensor", "preset"),
             "--sensor-height": ("sensor", "height"), "--backend": ("sensor", "backend"),
             "--gate": ("detector", "gate"), "--draws": ("experiment", "chance_draws")}


def _named_by_its_flag(exc, args):
    """``exc`` (a :class:`ConfigError` of the ``--set`` strings) naming the flag that set the
    key it refuses, when a flag did (no ``--set`` then sets it too: :func:`run_config_of`)."""
    from gradedge.experiments.cli.cli_helpers import named_by_flag

    given = [t.partition("=")[0].strip() for t in (getattr(args, "set", None) or [])]
    candidates = [(f"--set: [{table}]: {key}: ", flag) for flag, (table, key) in FLAG_KEYS.items()
                  if getattr(args, flag[2:].replace("-", "_"), None) is not None]
    # flags given to the config as keywords, not as --set strings
    candidates += [(f"[experiment]: {key}: ", f"--{key}") for key in ("seed", "radius")
                   if getattr(args, key, None) is not None]
    # the detector table as a whole (its constructor refused): --detector's, when no --set touched it
    if getattr(args, "detector", None) is not None and not any(g.startswith("detector.") for g in given):
        candidates.append(("--set: [detector]: ", "--detector"))
    return named_by_flag(exc, candidates)


def _file_has_sensor(path) -> bool:
    """Whether a config file names a multi-beam sensor (its ``[sensor]``, or an older 3-D run's table)."""
    if path is None:
        return False
    from gradedge.experiments.config import read_toml

    return bool({"sensor", "repeatability3d"} & set(read_toml(path)))


def _run_name(config, scene) -> str:
    d = config.experiment.detector.name
    if config.kind == "log":
        return f"{Path(config.log).stem}_{d}"
    if config.kind == "scene3d":
        return f"{scene.name}_{config.sensor.preset}_{d}_3d"
    return f"{scene.name}_{d}"


def run_with_progress(config, desc: str, quiet: bool, scene=None, variants: bool = False, client=None):
    """:func:`~gradedge.experiments.pipeline.experiment.run_experiment` of ``config`` with a
    progress bar: scans read (a log), or steps of the scene's poses × realisations (a
    scene, ``scene`` loaded already or loaded here); on ``client``'s Dask cluster when given."""
    from gradedge.experiments.pipeline.experiment import run_experiment

    if config.kind == "log":
        with log_progress(desc, quiet) as step:
            return run_experiment(config, progress=step, variants=variants, client=client)
    if scene is None:
        import gradedge.scenes as scenes

        scene = scenes.load(config.experiment.scene)
    repeats = config.protocol.repeats if config.protocol.enabled else 1
    with progress_bar(len(scene.poses) * repeats + (3 if config.kind == "scene" else 0), desc, quiet) as step:
        return run_experiment(config, progress=step, scene=scene, client=client)


def cmd_repeatability(args, *, default_scene: str | None = None, default_sensor: str | None = None) -> int:
    from gradedge.experiments.pipeline.output import write_result
    from gradedge.experiments.pipeline.summaries import summary
    from gradedge.experiments.results import RunDir
    from gradedge.experiments.viz.figure_jobs import RepeatabilityFigures, figure_pool
    from gradedge.experiments.viz.figure_output import RUN_DPI, FigureOptions, figure_options

    options = figure_options(args, FigureOptions(dpi=RUN_DPI))  # checked before any computation
    scene_figures = args.log is None and getattr(args, "sensor", None) is None and default_sensor is None
    # The figure workers start first: they import matplotlib while this process imports
    # the simulator and simulates; they are given the figures once the run is computed.
    with figure_pool(0 if args.no_figures or not scene_figures else None) as pool:
        config = run_config_of(args, default_scene=default_scene, default_sensor=default_sensor)
        scene = None
        if config.kind != "log":
            import gradedge.scenes as scenes

            scene = scenes.load(config.experiment.scene)
            logging.getLogger("gradedge").debug(f"config and scene {scene.name!r} loaded (the simulator imported)")
        if args.variants and config.kind != "log":
            raise ValueError("--variants applies to a log run: a 2-D scene run always scores the far-side and "
                             "gradient-only placements, a multi-beam run has none")
        if (args.scheduler is not None or args.workers) and config.kind == "scene" and not config.protocol.enabled:
            raise ValueError("--scheduler and --workers distribute a run's windows; a 2-D scene without the protocol "
                             "is one window, scored in this process: drop them or enable [protocol]")
        with cluster_client(args) as client, \
                RunDir(args.out, _run_name(config, scene), kind="repeatability") as run_dir, \
                RepeatabilityFigures(run_dir.path, options, pool) as figures:
            result = run_with_progress(config, "repeatability", args.quiet, scene, variants=args.variants,
                                       client=client)
            metrics = write_result(result, run_dir.path, figures=not args.no_figures, figure_options=options,
                                   figure_jobs=figures if config.kind == "scene" and not args.no_figures else None)
    echo(summary(metrics, result.kind))
    echo(f"\nresults: {run_dir.final}")
    return 0


def add_run_arguments(p, *, scene_help: str, sensor_help: str) -> None:
    """The flags of a run on any source (``repeatability``, ``repeatability3d``)."""
    p.add_argument("--scene", help=scene_help)
    p.add_argument("--sensor", metavar="PRESET", help=sensor_help)
    p.add_argument("--config", help="run config TOML (see `gradedge config dump`; a saved config.toml reruns its run)")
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
    g = p.add_argument_group("multi-beam sensors", "with --sensor (or a [sensor] table): a 3-D run")
    g.add_argument("--sensor-height", type=float, help="m above z = 0 (default 1.8; sets sensor.height)")
    g.add_argument("--backend", choices=("pybullet", "embree"), help="ray casting (default pybullet)")
    g = p.add_argument_group("real logs", "run on a CARMEN log or ROS bag instead of a scene")
    g.add_argument("--log", help="CARMEN log or ROS bag with poses")
    g.add_argument("--spacing", type=float, help="least travel between the scans of a window in m (default 1.0)")
    g.add_argument("--window", type=int, help="scans per window (default 5)")
    g.add_argument("--stride", type=int, help="chain scans between window starts (default = window: no overlap)")
    g.add_argument("--max-windows", type=int, help="stop after this many windows")
    g.add_argument("--variants", action="store_true", help="also score the far-side and gradient-only placements "
                   "(as simulated runs always do; doubles the run time)")
    log_arguments(g)
    cluster_arguments(p)


def add_parser(subparsers):
    """Register ``gradedge repeatability [--scene S [--sensor PRESET] | --log LOG] ...``."""
    p = subparsers.add_parser("repeatability", help="the multi-position repeatability experiment (Section 5) on a "
                              "scene (2-D or, with --sensor, 3-D) or a log")
    add_run_arguments(p, scene_help="scene name or file (default from config: paper_outdoor)",
                      sensor_help=f"a multi-beam sensor preset ({', '.join(LEVEL_SENSORS)}): a 3-D run "
                                  "(default: the config's 2-D ladar)")
    p.set_defaults(func=cmd_repeatability)
    return p
