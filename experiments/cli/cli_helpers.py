"""What several commands share: progress bars, the log-reading options, a Dask cluster and their flags."""

from __future__ import annotations

import sys
from contextlib import contextmanager

__all__ = ["progress_bar", "log_progress", "read_options", "fmt", "set_argument", "log_arguments", "printable", "echo",
           "named_by_flag", "cluster_arguments", "cluster_client"]

#: Control characters (C0 but newline and tab, DEL, C1) and their escapes: a terminal
#: acts on them (ESC starts a title change or a colour), so text from a log, a scene or
#: any other input is shown with ``\x1b`` in their place.
_CONTROLS = {c: f"\\x{c:02x}" for c in (*range(0x00, 0x20), *range(0x7f, 0xa0)) if chr(c) not in "\n\t"}


def printable(text) -> str:
    """``str(text)`` with every control character but newline and tab (C0, DEL, C1)
    escaped as ``\\xNN``: what the CLI prints of anything read from input."""
    return str(text).translate(_CONTROLS)


def echo(*parts, **kwargs) -> None:
    """``print`` of :func:`printable` text: every table, summary and message of a command."""
    print(*(printable(p) for p in parts), **kwargs)


def named_by_flag(exc, candidates):
    """``exc`` (a config error) as the error of the flag that gave the value it refuses: the
    first ``(prefix, flag)`` of ``candidates`` whose prefix (the table and key the flag's
    value went to) begins its message, that prefix replaced by the flag; else ``exc``."""
    from gradedge.experiments.config import ConfigError

    text = str(exc)
    for prefix, flag in candidates:
        if text.startswith(prefix):
            return ConfigError(text[len(prefix):], file=flag)
    return exc


@contextmanager
def progress_bar(total, desc, quiet):
    """A tqdm bar on stderr for the duration of a run; yields its step callable (None if quiet)."""
    if quiet:
        yield None
        return
    from tqdm import tqdm

    with tqdm(total=total, desc=desc, unit="step", file=sys.stderr, leave=False) as bar:
        yield bar.update


@contextmanager
def log_progress(desc, quiet):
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


def read_options(args, base=None, log=None):
    """The log-reading flags (--range-sigma, --topic, --pose-topic, --lenient) over
    ``base``; with ``log`` (its path), --topic and --pose-topic refused at once for a log
    that is no ROS bag (read later, they fail where they are first used, named by what
    used them)."""
    from gradedge.experiments.sources.log_config import ReadOptions

    from gradedge.experiments.config import ConfigError

    if log is not None:
        from pathlib import Path

        import gradedge.io as gio

        for flag, value in (("--topic", args.topic), ("--pose-topic", args.pose_topic)):
            if value is not None and Path(str(log)).exists() and not gio.is_rosbag(log):
                raise ValueError(f"{flag}: only for ROS bags; {log} is read as a CARMEN log")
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


def fmt(v, digits=2):
    """A number as the console tables print it (:func:`gradedge.experiments.pipeline.summaries.fmt`)."""
    from gradedge.experiments.pipeline.summaries import fmt as table_fmt

    return table_fmt(v, digits)


def set_argument(parser, extra: str = "", config: bool = True):
    """``--set KEY=VALUE``; ``config`` False for a command without ``--config`` (its help
    then says nothing of one)."""
    order = "applied after --config, before the other flags." if config else "applied before the other flags."
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="set one config key, a dotted path of the TOML tables (repeatable): "
                             f"--set detector.gate=16 --set ladar.noise.sigma0=0.01; {order}" + extra)


def log_arguments(group):
    group.add_argument("--range-sigma", help="range noise of the sensor: auto (default: estimated from the log), "
                       "SIGMA or SIGMA0+SLOPEr in m (e.g. 0.01: sigma = 1 cm)")
    group.add_argument("--lenient", action="store_true", help="skip bad lines (counted in the results)")
    group.add_argument("--topic", help="LaserScan topic of a ROS bag")
    group.add_argument("--pose-topic", help="pose topic of a ROS bag: nav_msgs/Odometry (e.g. /odom) or "
                       "tf2_msgs/TFMessage (/tf); default the only one; none: no poses")


def detector_sets(args) -> list:
    """The ``--set`` strings of a run command, ``--detector NAME`` first as
    ``detector.name=NAME``: the named detector starts from its own defaults and the
    ``--set detector.*`` keys then apply to it (``--detector planar --set
    detector.gate=3`` runs planar at gate 3).  Applied after the sets, as it once was,
    the flag replaced the whole detector table and dropped the gate silently."""
    sets = list(getattr(args, "set", None) or [])
    name = getattr(args, "detector", None)
    return ([f"detector.name={name}"] if name is not None else []) + sets


def cluster_arguments(p, workers: bool = True) -> None:
    """The flags of a run on a Dask cluster (``repeatability``, ``repeatability3d``,
    ``compare``): ``--workers N`` (a local cluster; without ``workers`` the caller has
    its own ``--workers``), ``--scheduler ADDRESS``, ``--security FILE`` (docs/sweep.md)."""
    g = p.add_argument_group("a Dask cluster", "score the windows (or a compare's detectors) on worker processes: "
                             "the same results as a run here (docs/sweep.md, 'Other commands on a cluster')")
    if workers:
        g.add_argument("--workers", type=int, metavar="N",
                       help="a local Dask cluster of N worker processes (default: none, everything in this process; "
                            "0 the same)")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="an existing Dask scheduler, tcp://host:port (tls://host:port with --security)")
    g.add_argument("--security", metavar="FILE", help="TOML file with a [security] table of distributed.Security "
                   "fields (TLS certificates) for the cluster")


@contextmanager
def cluster_client(args, workers=None):
    """The Dask client of :func:`cluster_arguments`' flags
    (:func:`gradedge.experiments.tools.sweep.cluster.open_client`, as ``gradedge sweep``
    opens it): to ``--scheduler``, else a local cluster of ``workers`` processes
    (default ``--workers``); yields None when neither asks for one (run in this process)."""
    workers = getattr(args, "workers", None) if workers is None else workers
    scheduler = getattr(args, "scheduler", None)
    if scheduler is not None and workers:
        raise ValueError("--workers starts a local cluster and --scheduler names an existing one: give one of them")
    if workers is not None and workers < 0:
        raise ValueError(f"--workers must be >= 0, got {workers}")
    if workers:
        from gradedge.experiments.cpus import check_local_processes

        check_local_processes(workers)
    if scheduler is None and not workers:
        if getattr(args, "security", None) is not None:
            raise ValueError("--security is for a Dask cluster: --scheduler ADDRESS or --workers N")
        yield None
        return
    from gradedge.experiments.tools.sweep.cluster import load_security, open_client

    security = None if args.security is None else load_security(args.security)
    with open_client(workers or 0, scheduler, security=security) as client:
        yield client
