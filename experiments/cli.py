"""The ``gradedge`` command line: one entry point, thin subcommands.

Each subcommand parses its arguments, calls a public function that returns a result
object, and writes files.  Heavy imports happen inside the subcommands.  The
project's own errors (bad config, unknown scene or detector, a pose inside an
object, an unwritable folder, a bad log line) become one line on stderr and exit
status 2, as does a missing optional dependency (``rosbags`` for ROS bags).

``detect`` and ``repeatability --log`` run on real scans (:mod:`experiments.real`):
a ``.npz`` file is a scan saved by ``gradedge scan``, anything else a CARMEN log or
ROS bag read by :mod:`gradedge.io`.
"""

from __future__ import annotations

import argparse
import logging
import sys
from contextlib import contextmanager
from pathlib import Path

__all__ = ["main"]


@contextmanager
def _progress(total, desc, quiet):
    """A tqdm bar on stderr for the duration of a run; yields its step callable (None if quiet)."""
    if quiet:
        yield None
        return
    from tqdm import tqdm

    with tqdm(total=total, desc=desc, unit="step", file=sys.stderr, leave=False) as bar:
        yield bar.update


def _fmt(v, digits=2):
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _summary(metrics) -> str:
    from gradedge.experiments.scoring import summary_table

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
    lines.append(f"truth (within {t['tolerance_m']} m): precision {_fmt(t['precision'])}, recall {_fmt(t['recall'])}, "
                 f"f1 {_fmt(t['f1'])}")
    for key, sub in t["by_label"].items():
        lines.append(f"  {key:17s} precision {_fmt(sub['precision'])} recall {_fmt(sub['recall'])}")
    g = metrics["repeated_groups_at_true_discontinuities"]["all_poses"]
    lines.append(f"all-pose groups at a true view-independent edge: {g['real']} of {g['groups']}")
    lines.append(f"(the paper reports 18 features found from all five positions within 1 m)")
    return "\n".join(lines)


# --------------------------------------------------------------------------- commands
@contextmanager
def _log_progress(desc, quiet):
    """A tqdm bar over scans read (total unknown while streaming), windows as postfix."""
    if quiet:
        yield None
        return
    from tqdm import tqdm

    with tqdm(desc=desc, unit="scan", file=sys.stderr, leave=False) as bar:
        done = [0]

        def step(scans=0, windows=0):
            if windows:
                done[0] += windows
                bar.set_postfix_str(f"{done[0]} windows", refresh=False)
            bar.update(scans)

        yield step


def _read_options(args, base=None):
    from gradedge.experiments.real import ReadOptions

    from gradedge.experiments.config import ConfigError

    base = base if base is not None else ReadOptions()
    changes = {"range_sigma": args.range_sigma, "topic": args.topic, "pose_topic": args.pose_topic,
               "lenient": True if args.lenient else None}
    import dataclasses

    if args.range_sigma is not None:
        try:
            ReadOptions(range_sigma=args.range_sigma)
        except ConfigError as exc:
            reason = str(exc).split("range_sigma: ", 1)[-1]
            raise ConfigError(f"--range-sigma {args.range_sigma[:80]!r}: {reason}") from None
    return dataclasses.replace(base, **{k: v for k, v in changes.items() if v is not None})


def cmd_repeatability_log(args) -> int:
    from gradedge.experiments.figure_output import RUN_DPI, FigureOptions, figure_options
    from gradedge.experiments.real import load_log_config, run_log_repeatability, summary, write_log_repeatability
    from gradedge.experiments.results import RunDir

    if args.scene is not None:
        raise ValueError("--scene and --log exclude each other: a log brings its own scans")
    base = load_log_config(args.config, args.set)
    overrides = {"seed": args.seed, "radius": args.radius}
    if args.detector is not None:
        overrides["detector"] = {"name": args.detector}
    run = base.replace(log=args.log, experiment=overrides,
                       windows={"spacing": args.spacing, "window": args.window, "stride": args.stride,
                                "max_windows": args.max_windows})
    import dataclasses

    run = dataclasses.replace(run, read=_read_options(args, run.read))
    options = figure_options(args, FigureOptions(dpi=RUN_DPI))  # checked before any computation
    with RunDir(args.out, f"{Path(args.log).stem}_{run.experiment.detector.name}") as run_dir:
        with _log_progress("repeatability", args.quiet) as step:
            result = run_log_repeatability(args.log, run, variants=args.variants, progress=step)
        metrics = write_log_repeatability(result, run_dir.path, figures=not args.no_figures, figure_options=options)
    print(summary(metrics))
    print(f"\nresults: {run_dir.final}")
    return 0


def cmd_repeatability(args) -> int:
    if args.log is not None:
        return cmd_repeatability_log(args)
    used = [f"--{k.replace('_', '-')}" for k in ("spacing", "window", "stride", "max_windows", "range_sigma", "topic",
                                                   "pose_topic")
            if getattr(args, k) is not None] + (["--lenient"] if args.lenient else [])
    if used:
        raise ValueError(f"{', '.join(used)} only apply to real logs (--log LOG)")
    from gradedge.experiments.config import load_config
    from gradedge.experiments.repeatability import run_repeatability
    from gradedge.experiments.results import RunDir, write_repeatability

    overrides = {"scene": args.scene, "seed": args.seed, "radius": args.radius}
    if args.detector is not None:
        overrides["detector"] = {"name": args.detector}
    from gradedge.experiments.figure_jobs import RepeatabilityFigures, figure_pool
    from gradedge.experiments.figure_output import RUN_DPI, FigureOptions, figure_options

    options = figure_options(args, FigureOptions(dpi=RUN_DPI))  # checked before any computation
    # The figure workers start first: they import matplotlib while this process imports
    # the simulator (load_config's ladar table) and simulates (experiments.figure_jobs).
    with figure_pool(0 if args.no_figures else None) as pool:
        config = load_config(args.config, args.set, **overrides)
        import gradedge.scenes as scenes

        scene = scenes.load(config.scene)
        logging.getLogger("gradedge").debug(f"config and scene {scene.name!r} loaded (the simulator imported)")
        with RunDir(args.out, f"{scene.name}_{config.detector.name}") as run_dir, \
                RepeatabilityFigures(run_dir.path, options, pool) as figures:
            with _progress(len(scene.poses) + 3, "repeatability", args.quiet) as step:
                result = run_repeatability(config, scene=scene, progress=step,
                                           listener=None if args.no_figures else figures)
            metrics = write_repeatability(result, run_dir.path, figures=not args.no_figures, figure_options=options,
                                          figure_jobs=figures)
    print(_summary(metrics))
    print(f"\nresults: {run_dir.final}")
    return 0


def cmd_check(args) -> int:
    from gradedge.experiments.check import check, format_table, load_metrics, update_golden

    metrics = load_metrics(args.run_dir)
    if args.update:
        path, left_out = update_golden(metrics, args.golden)
        print(f"golden {path} blessed from {args.run_dir}"
              + (f" (left out, no number in this run: {', '.join(left_out)})" if left_out else ""))
        return 0
    rows = check(metrics, args.golden)
    print(format_table(rows))
    bad = [r.metric for r in rows if not r.holds]
    better = [r.metric for r in rows if r.verdict == "improved"]
    if bad:
        print(f"\n{len(bad)} regression(s): {', '.join(bad)}")
        return 1
    print(f"\nall {len(rows)} metrics hold" + (f"; improved: {', '.join(better)} (bless with --update)"
                                              if better else ""))
    return 0


def cmd_list(args) -> int:
    """``gradedge list detectors|scenes``: the names a config or flag takes, one a line,
    with the first line of each one's description."""
    if args.what == "detectors":
        import gradedge as ge

        # plugins are listed from their entry points, not imported: a broken one still shows
        for name, origin in ge.available_detectors():
            if origin == "built-in":
                spec = ge.resolve_detector(name)
                kinds = ",".join(spec.kinds) or "-"
                print(f"{name:12s} {kinds:18s} built-in  {spec.summary()}")
            else:
                print(f"{name:12s} {'?':18s} {origin}")
    else:
        import gradedge.scenes as scenes

        for name in scenes.available():
            scene = scenes.load(name)
            print(f"{name:14s} {len(scene.poses)} poses, {len(scene.objects)} objects  {scene.description}")
    return 0


def cmd_config_dump(args) -> int:
    from gradedge.experiments.config import ExperimentConfig, dump_toml

    sys.stdout.write(dump_toml(ExperimentConfig().to_dict()))
    return 0


def _parse_pose(index, pose_deg, scene):
    """The scan pose (x m, y m, heading rad): ``--pose INDEX`` of the scene's poses,
    or ``--pose-deg X,Y,HEADING`` (heading in degrees, as in scene files), or the
    scene's first pose."""
    import math

    if pose_deg is not None:
        parts = pose_deg.split(",")
        try:
            x, y, h = (float(p) for p in parts)
        except ValueError:
            raise ValueError(f"--pose-deg must be x,y,heading_deg (m, m, degrees), got {pose_deg!r}") from None
        if not all(math.isfinite(v) for v in (x, y, h)):
            raise ValueError(f"--pose-deg must hold finite numbers, got {pose_deg!r}")
        return (x, y, math.radians(h))
    if index is None:
        return scene.poses[0]
    try:
        i = int(index)
    except ValueError:
        hint = f"; for x,y,heading in degrees use --pose-deg {index}" if "," in index else ""
        raise ValueError(f"--pose must be a pose index of the scene, got {index!r}{hint}") from None
    if not 0 <= i < len(scene.poses):
        raise ValueError(f"--pose index {i} out of range: scene {scene.name!r} has {len(scene.poses)} poses")
    return scene.poses[i]


def cmd_scan(args) -> int:
    import numpy as np

    import gradedge.scenes as scenes
    import gradedge.sim as sim
    from gradedge.experiments.config import load_config
    from gradedge.experiments.scanfile import check_scan_path, save_scan

    config = load_config(args.config, args.set, scene=args.scene, seed=args.seed)
    scene = scenes.load(config.scene)
    pose = _parse_pose(args.pose, args.pose_deg, scene)
    check_scan_path(args.out, force=args.force)  # before simulating
    with sim.World(scene) as world:
        scan = sim.Ladar(config.ladar_config()).scan(world, pose, np.random.default_rng(config.seed))
    path = save_scan(scan, args.out, force=args.force)
    print(f"{len(scan)} samples from pose {tuple(round(float(v), 3) for v in pose)} of {scene.name} -> {path}")
    return 0


def _detector_config(args):
    """The detector of ``detect``: name, gate (None: the detector's own) and update rule,
    then ``--set detector.KEY=VALUE`` (only the ``[detector]`` table applies here)."""
    from gradedge.experiments.config import DetectorConfig, detector_with_sets

    detector = DetectorConfig(name=args.detector, gate=args.gate)
    if args.update is not None:
        if not detector.takes_update:
            raise ValueError(f"--update applies to the gradient detectors, not to {args.detector!r}")
        detector = DetectorConfig(name=args.detector, gate=args.gate, update=args.update)
    return detector_with_sets(detector, args.set, "detect")


def cmd_detect_log(args) -> int:
    from gradedge.experiments.real import detect_log, write_log_detection
    from gradedge.experiments.results import RunDir

    detector = _detector_config(args)
    read = _read_options(args)
    with RunDir(args.out, f"detect_{Path(args.file).stem}_{args.detector}") as run:
        with _log_progress("detect", args.quiet) as step:
            det = detect_log(args.file, detector, read, max_scans=args.max_scans, progress=step)
        m = write_log_detection(det, run.path)
        _write_detect_config(run.path, detector, {"log": {"path": str(args.file), **det.read.to_dict()}})
    run_dir = run.final
    rd = m["read"]
    print(f"{m['scans']} scans ({m['posed_scans']} with poses) from {m['source']} ({rd['format']}), "
          f"{rd['no_return']} no-returns -> +inf, {rd['skipped']} bad lines skipped"
          + (" (lenient)" if rd["skipped"] else "")
          + (f", poses from {rd['pose_topic']}" if rd.get("pose_topic") else "")
          + (f", {rd['dropped']} scans dropped (stamped outside the poses' time range)" if rd.get("dropped") else "")
          + (", file truncated: only the scans before the break are kept (lenient)" if rd.get("truncated") else ""))
    print(f"range noise: {m['noise']['model']['description']} ({m['noise']['source']})")
    print(f"{m['events']} events {m['events_by_kind']}, per scan mean {m['events_per_scan']['mean']:.1f} "
          f"-> {run_dir / 'events.csv'}")
    return 0


def _write_detect_config(run_dir, detector, source: dict) -> None:
    """``config.toml`` of a detect run: the detector table and what it ran on."""
    import dataclasses

    from gradedge.experiments.config import dump_toml
    from gradedge.experiments.results import write_run_json

    tables = {**{k: (v if isinstance(v, dict) else {"path": v}) for k, v in source.items()},
              "detector": {k: v for k, v in dataclasses.asdict(detector).items() if v is not None}}
    (run_dir / "config.toml").write_text(dump_toml(tables), encoding="utf-8")
    if not (run_dir / "run.json").exists():
        write_run_json(run_dir, {})


def cmd_detect(args) -> int:
    # A .npz is a scan saved by `gradedge scan`; anything else is a log or bag for gradedge.io.
    if Path(args.file).suffix != ".npz":
        return cmd_detect_log(args)
    used = [f"--{k.replace('_', '-')}" for k in ("range_sigma", "topic", "pose_topic", "max_scans")
            if getattr(args, k) is not None]
    if used or args.lenient:
        raise ValueError(f"{', '.join(used + (['--lenient'] if args.lenient else []))} only apply to logs and bags, "
                         f"not to a .npz scan")
    import gradedge as ge
    from gradedge.experiments.results import RunDir
    from gradedge.experiments.scanfile import load_scan, write_events

    scan = load_scan(args.file)
    detector = _detector_config(args)
    with RunDir(args.out, f"detect_{Path(args.file).stem}_{args.detector}") as run:
        result = ge.detect_scan(scan, detector=args.detector, **detector.kwargs())
        write_events(scan, result, run.path / "events.csv")
        _write_detect_config(run.path, detector, {"scan": str(args.file)})
    path = run.final / "events.csv"
    kinds = {k: len(result.of_kind(k)) for k in ge.EVENT_KINDS if result.of_kind(k) or k in ge.STREAM_KINDS}
    print(f"{len(scan)} samples, {result.indices.size} features, events {kinds} -> {path}")
    return 0


def cmd_compare(args) -> int:
    import gradedge as ge
    from gradedge.experiments.compare import compare_log, compare_scene, write_compare
    from gradedge.experiments.results import RunDir

    names = (sorted({name for name, _ in ge.available_detectors()}) if args.detectors == "all"
             else [d.strip() for d in args.detectors.split(",") if d.strip()])
    if not names:
        from gradedge.experiments.config import ConfigError

        known = ", ".join(sorted({name for name, _ in ge.available_detectors()}))
        raise ConfigError(f"--detectors {args.detectors[:80]!r} names no detectors: expected all or comma-separated "
                          f"names of {known}")
    if args.log is not None:
        if args.scene is not None:
            raise ValueError("--scene and --log exclude each other: a log brings its own scans")
        import dataclasses

        from gradedge.experiments.real import load_log_config

        run = load_log_config(args.config, args.set).replace(
            log=args.log, experiment={"seed": args.seed},
            windows={"spacing": args.spacing, "max_windows": args.max_windows})
        run = dataclasses.replace(run, read=_read_options(args, run.read))
        tables, name = run.to_dict(), Path(args.log).stem
    else:
        if args.spacing is not None or args.max_windows is not None or args.workers is not None:
            raise ValueError("--spacing, --max-windows and --workers only apply to real logs (--log LOG)")
        from gradedge.experiments.config import load_config

        config = load_config(args.config, args.set, scene=args.scene, seed=args.seed)
        tables, name = config.to_dict(), None  # the scene's name, known once it is loaded
    with RunDir(args.out, f"compare_{name or 'scene'}") as run_dir:
        with _progress(len(names), "compare", args.quiet) as step:
            if args.log is not None:
                result = compare_log(args.log, run, names, progress=step, workers=args.workers)
            else:
                result = compare_scene(config, names, progress=step)
                run_dir.name = f"compare_{result.source}"
        write_compare(result, run_dir.path, config=tables)
    print(result.markdown())
    print(f"\nresults: {run_dir.final}")
    return 0


# --------------------------------------------------------------------------- parser
def _set_argument(parser):
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="set one config key, a dotted path of the TOML tables (repeatable): "
                             "--set detector.gate=16 --set ladar.noise.sigma0=0.01; applied after --config, "
                             "before the other flags")


def _log_arguments(group):
    group.add_argument("--range-sigma", help="range noise of the sensor: auto (default: estimated from the log), "
                       "SIGMA or SIGMA0+SLOPEr in m (e.g. 0.01: sigma = 1 cm)")
    group.add_argument("--lenient", action="store_true", help="skip bad lines (counted in the results)")
    group.add_argument("--topic", help="LaserScan topic of a ROS bag")
    group.add_argument("--pose-topic", help="pose topic of a ROS bag: nav_msgs/Odometry (e.g. /odom) or "
                       "tf2_msgs/TFMessage (/tf); default the only one; none: no poses")


def _version() -> str:
    import gradedge as ge

    from gradedge.stream import KERNEL_BUILT

    if ge.KERNEL == "c":
        kernel = "compiled C kernel"
    elif KERNEL_BUILT:
        kernel = "pure-Python kernel (GRADEDGE_KERNEL=python)"
    else:
        kernel = "pure-Python kernel (the C extension is not built)"
    try:  # the harness's association (numpy only, like the core): which path it runs
        from gradedge.experiments import association
    except ImportError:
        return f"gradedge {ge.__version__} ({kernel})"
    if association.KERNEL == "c":
        assoc = "compiled association"
    elif association.ASSOC_UNAVAILABLE is None:
        assoc = "pure-Python association (GRADEDGE_KERNEL=python)"
    else:
        assoc = f"pure-Python association: {association.ASSOC_UNAVAILABLE}"
    return f"gradedge {ge.__version__} ({kernel}; {assoc})"


#: Subcommands defined in modules of their own, and those modules.
_COMMAND_MODULES = (("figures", "gradedge.experiments.figures"), ("sweep", "gradedge.experiments.sweep"),
                    ("repeatability3d", "gradedge.experiments.three_d"))
#: The subcommands defined in this module.
_OWN_COMMANDS = ("repeatability", "scan", "detect", "compare", "check", "list", "config")
#: The global options (before the command) that take no value.
_GLOBAL_FLAGS = ("-v", "--verbose", "-q", "--quiet")


def _command_of(argv) -> str | None:
    """The subcommand ``argv`` names after the global flags, or None (none, or ``--help``)."""
    for arg in argv:
        if arg in _GLOBAL_FLAGS:
            continue
        return None if arg.startswith("-") else arg
    return None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``gradedge`` parser.  ``command``: the subcommand about to be parsed; when it
    is one defined here, the modules of :data:`_COMMAND_MODULES` are not imported (their
    subcommands cannot be parsed then), which saves 0.04 s of the default run's start,
    0.1 s without bytecode caches."""
    own = command in _OWN_COMMANDS
    ap = argparse.ArgumentParser(prog="gradedge", description="On-line gradient-based surface discontinuity "
                                 "detection (Adams) and its simulated evaluation harness.")
    ap.add_argument("--version", action="version", version=_version())
    talk = ap.add_mutually_exclusive_group()
    talk.add_argument("-v", "--verbose", action="store_true",
                      help="debug messages (timings of each stage) and the traceback of an internal error")
    talk.add_argument("-q", "--quiet", dest="global_quiet", action="store_true",
                      help="errors only: no progress bars, no warnings")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("repeatability", help="the multi-position repeatability experiment (Section 5)")
    p.add_argument("--scene", help="scene name or file (default from config: paper_outdoor)")
    p.add_argument("--config", help="experiment config TOML (see `gradedge config dump`)")
    _set_argument(p)
    p.add_argument("--detector", help="detector name: gradient, unscented, planar, ... (gradedge list detectors), "
                   "or module:Class for one's own (docs/plugins.md)")
    p.add_argument("--radius", type=float, help="association radius in m (default 1.0, footnote 5)")
    p.add_argument("--seed", type=int, help="random seed (default 0)")
    p.add_argument("--out", default="results", help="results folder (default results/)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    from gradedge.experiments.figure_output import RUN_DPI, add_figure_arguments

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
    _log_arguments(g)
    p.set_defaults(func=cmd_repeatability)

    p = sub.add_parser("scan", help="simulate one scan to an .npz file")
    p.add_argument("--scene", help="scene name or file")
    p.add_argument("--config", help="experiment config TOML (its [ladar] table is used)")
    _set_argument(p)
    where = p.add_mutually_exclusive_group()
    where.add_argument("--pose", help="pose index of the scene (default 0: the first pose)")
    where.add_argument("--pose-deg", metavar="X,Y,HEADING", help="any pose: x, y in m and heading in degrees")
    p.add_argument("--seed", type=int, help="random seed")
    p.add_argument("--out", default="scan.npz", help="output file (default scan.npz); an existing file is "
                   "refused unless --force")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.set_defaults(func=cmd_scan)

    p = sub.add_parser("detect", help="run a detector on a saved scan, a CARMEN log or a ROS bag; write its events")
    p.add_argument("file", help="a scan saved by `gradedge scan` (.npz), or a CARMEN log or ROS bag")
    p.add_argument("--detector", default="gradient", help="detector name (default gradient), or module:Class "
                   "(docs/plugins.md)")
    p.add_argument("--gate", type=float, help="gate on D = v²/s (default the detector's own: 16 for gradient and unscented, 9 for planar)")
    p.add_argument("--update", choices=["nearer", "both"], help="update rule of the gradient detectors")
    _set_argument(p)
    p.add_argument("--out", default="results", help="results folder (default results/)")
    g = p.add_argument_group("logs and bags")
    g.add_argument("--max-scans", type=int, help="stop after this many scans")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    _log_arguments(g)
    p.set_defaults(func=cmd_detect)

    p = sub.add_parser("compare", help="every detector on the same scans, one table")
    p.add_argument("--scene", help="scene name or file (default from config: paper_outdoor)")
    p.add_argument("--config", help="experiment config TOML")
    _set_argument(p)
    p.add_argument("--detectors", default="all", help="comma-separated detector names or module:Class, or all "
                   "(default: the built-ins and installed plugins)")
    p.add_argument("--seed", type=int, help="random seed (default 0)")
    p.add_argument("--out", default="results", help="results folder (default results/)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    g = p.add_argument_group("real logs")
    g.add_argument("--log", help="CARMEN log or ROS bag with poses")
    g.add_argument("--spacing", type=float, help="least travel between the scans of a window in m (default 1.0)")
    g.add_argument("--max-windows", type=int, help="stop after this many windows")
    g.add_argument("--workers", type=int, help="processes running the detectors (default: one per core)")
    _log_arguments(g)
    p.set_defaults(func=cmd_compare)

    if not own:
        import importlib

        for _name, module in _COMMAND_MODULES:
            importlib.import_module(module).add_parser(sub)

    p = sub.add_parser("check", help="compare a run's metrics.json with a golden file; exit 1 on a regression")
    p.add_argument("run_dir", help="a results folder (or its metrics.json)")
    p.add_argument("--golden", required=True, help="golden TOML file (see experiments/golden/)")
    p.add_argument("--update", action="store_true", help="write or refresh the golden file from this run")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("list", help="list the detectors or the shipped scenes")
    p.add_argument("what", choices=["detectors", "scenes"])
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("config", help="configuration utilities")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION")
    csub.required = True
    d = csub.add_parser("dump", help="print the full default config as TOML")
    d.set_defaults(func=cmd_config_dump)
    return ap


def _one_line_results_warnings() -> None:
    """Show a :class:`~experiments.results.ResultsWarning` (``latest`` left alone) as one line on stderr."""
    import warnings

    from gradedge.experiments.results import ResultsWarning

    if getattr(warnings.showwarning, "_gradedge", False):
        return
    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, ResultsWarning):
            logging.getLogger("gradedge").warning(str(message))
        else:
            shown(message, category, filename, lineno, file, line)

    show._gradedge = True
    warnings.showwarning = show


class _OneLine(logging.Formatter):
    """``gradedge: warning: message`` -- the style of the error lines."""

    def format(self, record):
        return f"gradedge: {record.levelname.lower()}: {record.getMessage()}"


def _configure_logging(verbose: bool, quiet: bool) -> None:
    """The ``gradedge`` logger to stderr, one line per message: WARNING by default,
    DEBUG under ``-v``, ERROR under ``-q``.  Library modules log to children of it
    (``logging.getLogger(__name__)`` in ``gradedge.experiments``, ``gradedge.sim``, ...)
    and never configure handlers themselves."""
    log = logging.getLogger("gradedge")
    for h in list(log.handlers):
        if getattr(h, "_gradedge", False):
            log.removeHandler(h)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_OneLine())
    handler._gradedge = True
    log.addHandler(handler)
    log.setLevel(logging.DEBUG if verbose else logging.ERROR if quiet else logging.WARNING)
    log.propagate = False


#: The extra of pyproject.toml that installs each optional dependency.
_EXTRA_OF = {"pybullet": "sim", "trimesh": "sim", "scipy": "sim", "matplotlib": "experiments", "tqdm": "experiments",
             "rosbags": "ros", "dask": "sweep", "distributed": "sweep", "optuna": "sweep"}


def _missing_dependency(args, exc: ImportError) -> str:
    name = (getattr(exc, "name", None) or "").split(".")[0]
    extra = _EXTRA_OF.get(name)
    if extra is None:
        return str(exc)
    return (f"`gradedge {getattr(args, 'command', '')}` needs {name}, which is not installed: "
            f"pip install 'gradedge[{extra}]' (or 'gradedge[all]')")


def main(argv=None) -> int:
    """Run one command; ``argv`` None: the program's own, ``sys.argv[1:]``, and the
    process is about to exit (see :func:`_exiting`)."""
    if argv is None:
        _starting()
        try:
            return _main(sys.argv[1:])
        finally:
            _exiting()
    return _main(list(argv))


#: The gc thresholds of the ``gradedge`` program (Python's are 700, 10, 10).
GC_THRESHOLDS = (50_000, 20, 100)


def _starting() -> None:
    """As the ``gradedge`` program starts: collect garbage less often.  Its imports
    make many long-lived objects (numpy and PyBullet; scipy, trimesh and matplotlib in
    the commands that use them), which Python's default thresholds walk again and
    again (0.09 s of the default run's CPU when it still imported scipy and trimesh,
    measured with the collector off; 0.035 s left with these); cycles are still
    collected."""
    import gc

    gc.set_threshold(*GC_THRESHOLDS)


def _exiting() -> None:
    """Before the ``gradedge`` program exits: freeze the objects the gc tracks.  The
    interpreter's last collection would walk every object the imports made (0.1 s of
    the default run when it still imported scipy and trimesh) to free memory that the
    exit frees anyway; every file is closed and every worker joined by now."""
    import gc

    gc.freeze()


def _main(argv: list) -> int:
    args = build_parser(_command_of(argv)).parse_args(argv)
    if getattr(args, "global_quiet", False) and hasattr(args, "quiet"):
        args.quiet = True  # -q before the command silences its progress bar too
    _configure_logging(getattr(args, "verbose", False), getattr(args, "global_quiet", False))
    _one_line_results_warnings()
    try:
        return args.func(args)
    except (ValueError, OSError) as exc:
        # Our error types (gradedge.GradedgeError: ConfigError, SceneError, PoseError,
        # ResultsError, LogError, ...) are ValueErrors with a message naming the file,
        # table, key or parameter; so are the argument checks raised here as ValueError.
        print(f"gradedge: error: {exc}", file=sys.stderr)
        return 2
    except ImportError as exc:
        # an optional dependency that is missing: one line, and the extra that brings it
        print(f"gradedge: error: {_missing_dependency(args, exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("gradedge: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the one place a bug is reported, not hidden
        # Anything else is a bug of ours, not a user error: one line by default, the
        # traceback under -v.
        if getattr(args, "verbose", False):
            import traceback

            traceback.print_exc()
        print(f"gradedge: internal error (a bug, please report it): {type(exc).__name__}: {exc}"
              + ("" if getattr(args, "verbose", False) else "; run with -v for the traceback"), file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())
