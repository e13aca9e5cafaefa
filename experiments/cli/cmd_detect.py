"""``gradedge detect``: a detector on a saved scan, a CARMEN log or a ROS bag; its events.

A ``.npz`` file is a scan saved by ``gradedge scan`` (:func:`gradedge.detect_scan`),
anything else a log or bag read by :mod:`gradedge.io`
(:func:`gradedge.experiments.pipeline.log_detection.detect_log`).
"""

from __future__ import annotations

from pathlib import Path

from gradedge.experiments.cli.cli_helpers import echo, log_arguments, log_progress, read_options, set_argument

__all__ = ["add_parser", "cmd_detect_log", "cmd_detect"]


def _detector_config(args):
    """The detector of ``detect``: name, gate (None: the detector's own) and update rule,
    then ``--set detector.KEY=VALUE`` (only the ``[detector]`` table applies here)."""
    from gradedge.experiments.config import DetectorConfig, detector_with_sets, parse_set

    # a flag and a --set of the same key, or another detector by --set beside --gate or
    # --update (whose values were the first detector's): one value would be dropped unsaid
    given = {".".join(parse_set(t)[0]) for t in (args.set or ())}
    flags = {"--gate": args.gate is not None, "--update": args.update is not None}
    for flag, key in (("--gate", "detector.gate"), ("--update", "detector.update")):
        if flags[flag] and key in given:
            raise ValueError(f"{flag} and --set {key} both set {key}: give one of them")
    if "detector.name" in given and any(flags.values()):
        raise ValueError(f"--set detector.name with {' and '.join(f for f, on in flags.items() if on)}: those are "
                         f"the flags' detector's (--detector); give the detector with --detector")
    detector = DetectorConfig(name=args.detector, gate=args.gate)
    if args.update is not None:
        if not detector.takes_update:
            raise ValueError(f"--update applies to the gradient detectors, not to {args.detector!r}")
        detector = DetectorConfig(name=args.detector, gate=args.gate, update=args.update)
    return detector_with_sets(detector, args.set, "detect")


def cmd_detect_log(args) -> int:
    from gradedge.experiments.pipeline.log_detection import detect_log, write_log_detection
    from gradedge.experiments.results import RunDir

    detector = _detector_config(args)
    read = read_options(args, log=args.file)
    with RunDir(args.out, f"detect_{Path(args.file).stem}_{detector.name}", kind="detect") as run:
        with log_progress("detect", args.quiet) as step:
            # the rows go to events.csv as the scans are detected: memory does not grow with the log
            det = detect_log(args.file, detector, read, max_scans=args.max_scans, progress=step,
                             events_csv=run.path / "events.csv")
        m = write_log_detection(det, run.path)
        # the whole of what ran: the log by its absolute path, its read options, and the scan limit
        log_table = {"path": str(Path(args.file).resolve()), **det.read.to_dict(),
                     **({} if args.max_scans is None else {"max_scans": args.max_scans})}
        _write_detect_config(run.path, detector, {"log": log_table})
    run_dir = run.final
    rd = m["read"]
    echo(f"{m['scans']} scans ({m['posed_scans']} with poses) from {m['source']} ({rd['format']}), "
          f"{rd['no_return']} no-returns -> +inf, {rd['skipped']} bad lines skipped"
          + (" (lenient)" if rd["skipped"] else "")
          + (f", poses from {rd['pose_topic']}" if rd.get("pose_topic") else "")
          + (f", {rd['dropped']} scans dropped (stamped outside the poses' time range)" if rd.get("dropped") else "")
          + (", file truncated: only the scans before the break are kept (lenient)" if rd.get("truncated") else ""))
    echo(f"range noise: {m['noise']['model']['description']} ({m['noise']['source']})")
    features = m["events"] - sum(n for kind, n in m["events_by_kind"].items() if kind in ("gap", "resume"))
    echo(f"{m['events']} events {m['events_by_kind']}, per scan mean {m['events_per_scan']['mean']:.1f} "
         f"({features / max(1, m['scans']):.1f} features, gaps and resumes apart) -> {run_dir / 'events.csv'}")
    return 0


def _write_detect_config(run_dir, detector, source: dict) -> None:
    """``config.toml`` of a detect run: the detector table and what it ran on."""
    from gradedge.experiments.config import dump_toml
    from gradedge.experiments.results import write_run_json

    tables = {**{k: (v if isinstance(v, dict) else {"path": v}) for k, v in source.items()},
              "detector": detector.table()}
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
    from gradedge.experiments.sources.scanfile import load_scan, write_events

    scan = load_scan(args.file)
    detector = _detector_config(args)
    with RunDir(args.out, f"detect_{Path(args.file).stem}_{detector.name}", kind="detect") as run:
        result = ge.detect_scan(scan, detector=detector.name, **detector.kwargs())  # after --set detector.name
        write_events(scan, result, run.path / "events.csv")
        _write_detect_config(run.path, detector, {"scan": str(Path(args.file).resolve())})
    path = run.final / "events.csv"
    kinds = {k: len(result.of_kind(k)) for k in ge.EVENT_KINDS if result.of_kind(k) or k in ge.STREAM_KINDS}
    echo(f"{len(scan)} samples, {result.indices.size} features, events {kinds} -> {path}")
    return 0


def add_parser(subparsers):
    """Register ``gradedge detect FILE``."""
    p = subparsers.add_parser("detect", help="run a detector on a saved scan, a CARMEN log or a ROS bag; write its events")
    p.add_argument("file", help="a scan saved by `gradedge scan` (.npz), or a CARMEN log or ROS bag")
    p.add_argument("--detector", default="gradient", help="detector name (default gradient), or module:Class "
                   "(docs/plugins.md)")
    p.add_argument("--gate", type=float, help="gate on D = v²/s (default the detector's own: 16 for gradient and unscented, 9 for planar)")
    p.add_argument("--update", choices=["nearer", "both"], help="update rule of the gradient detectors")
    set_argument(p, config=False)
    p.add_argument("--out", default="results", help="results folder (default results/)")
    g = p.add_argument_group("logs and bags")
    g.add_argument("--max-scans", type=int, help="stop after this many scans")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    log_arguments(g)
    p.set_defaults(func=cmd_detect)
    return p
