"""The ``gradedge`` command line: one entry point, thin subcommands.

Each subcommand parses its arguments, calls a public function that returns a result
object, and writes files.  Heavy imports happen inside the subcommands.  The
project's own errors (bad config, unknown scene or detector, a pose inside an
object, an unwritable folder, a bad log line) become one line on stderr and exit
status 2, as does a missing optional dependency (``rosbags`` for ROS bags).  SIGINT
and SIGTERM interrupt a run alike (:class:`Terminated`): its temporary folder is
removed and its workers stopped, then one line and exit status 130 or 143.

``detect`` and ``repeatability --log`` run on real scans (:mod:`gradedge.experiments.pipeline.log_run`):
a ``.npz`` file is a scan saved by ``gradedge scan``, anything else a CARMEN log or
ROS bag read by :mod:`gradedge.io`.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

__all__ = ["main", "build_parser"]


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
        from gradedge.experiments.scoring import association
    except ImportError:
        return f"gradedge {ge.__version__} ({kernel})"
    if association.KERNEL == "c":
        assoc = "compiled association"
    elif association.ASSOC_UNAVAILABLE is None:
        assoc = "pure-Python association (GRADEDGE_KERNEL=python)"
    else:
        assoc = f"pure-Python association: {association.ASSOC_UNAVAILABLE}"
    from gradedge.experiments.scoring import protocol, protocol_fast

    if protocol.KERNEL == "c":
        proto = "compiled protocol"
    elif protocol_fast.PROTOCOL_UNAVAILABLE is None:
        proto = "pure-Python protocol (GRADEDGE_KERNEL=python)"
    else:
        proto = f"pure-Python protocol: {protocol_fast.PROTOCOL_UNAVAILABLE}"
    return f"gradedge {ge.__version__} ({kernel}; {assoc}; {proto})"


#: Subcommands whose modules are imported only when the parser must know them (another
#: command, ``--help``, a typo), and those modules.
_COMMAND_MODULES = (("figures", "gradedge.experiments.cli.cmd_figures"), ("sweep", "gradedge.experiments.cli.cmd_sweep"),
                    ("repeatability3d", "gradedge.experiments.cli.cmd_repeatability3d"),
                    ("report", "gradedge.experiments.cli.cmd_report"), ("twin", "gradedge.experiments.cli.cmd_twin"))


#: The subcommands whose modules build the parser on every start, in the order of
#: ``--help`` (the modules of :data:`_COMMAND_MODULES` come after the first four).
_OWN_MODULES = tuple((name, f"gradedge.experiments.cli.cmd_{name}") for name in
                     ("repeatability", "scan", "detect", "compare", "check", "list", "config"))
#: Their names.
_OWN_COMMANDS = tuple(name for name, _ in _OWN_MODULES)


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
    is one of :data:`_OWN_COMMANDS`, the modules of :data:`_COMMAND_MODULES` are not
    imported (their subcommands cannot be parsed then), which saves 0.04 s of the default run's start,
    0.1 s without bytecode caches."""
    own = command in _OWN_COMMANDS
    ap = argparse.ArgumentParser(prog="gradedge", description="On-line gradient-based surface discontinuity "
                                 "detection (Adams) and its simulated evaluation harness.")
    ap.add_argument("--version", action="version", version=_version())
    talk = ap.add_mutually_exclusive_group()
    talk.add_argument("-v", "--verbose", action="store_true",
                      help="debug messages (timings of each stage) and the traceback of an internal error")
    talk.add_argument("-q", "--quiet", dest="global_quiet", action="store_true",
                      help="errors only: no progress bars, no warnings, no tables or summaries (the results are "
                           "in the run's folder); config dump and list still print what they are for")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for _name, module in _OWN_MODULES[:4]:
        importlib.import_module(module).add_parser(sub)
    if not own:
        for _name, module in _COMMAND_MODULES:
            importlib.import_module(module).add_parser(sub)
    for _name, module in _OWN_MODULES[4:]:
        importlib.import_module(module).add_parser(sub)
    return ap


def _one_line_results_warnings() -> None:
    """Show a :class:`~gradedge.experiments.results.ResultsWarning` (``latest`` left alone) as one line on stderr."""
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
        from gradedge.experiments.cli.cli_helpers import printable

        return f"gradedge: {record.levelname.lower()}: {printable(record.getMessage())}"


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


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread as SIGINT raises KeyboardInterrupt, so that the
    same clean-up runs (a results folder's temporary folder removed, the figure
    workers stopped); the program then exits 143 (128 + SIGTERM)."""


def _on_sigterm(signum, frame):
    import signal

    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM ends the process at once
    raise Terminated


def main(argv=None) -> int:
    """Run one command; ``argv`` None: the program's own, ``sys.argv[1:]``, and the
    process is about to exit (see :func:`_exiting`)."""
    if argv is None:
        _starting()
        try:
            return _main(sys.argv[1:])
        except Terminated:  # before or after _main's own handler (while parsing, say)
            print("gradedge: terminated (SIGTERM)", file=sys.stderr)
            return 143
        except KeyboardInterrupt:  # the same for a Ctrl-C
            print("gradedge: interrupted", file=sys.stderr)
            return 130
        finally:
            _exiting()
    return _main(list(argv))


#: The gc thresholds of the ``gradedge`` program (Python's are 700, 10, 10).
GC_THRESHOLDS = (50_000, 20, 100)


def _starting() -> None:
    """As the ``gradedge`` program starts: SIGTERM handled like SIGINT (:class:`Terminated`;
    the program's, not a library caller's), and garbage collected less often.  Its imports
    make many long-lived objects (numpy and PyBullet; scipy, trimesh and matplotlib in
    the commands that use them), which Python's default thresholds walk again and
    again (0.09 s of the default run's CPU when it still imported scipy and trimesh,
    measured with the collector off; 0.035 s left with these); cycles are still
    collected."""
    import gc
    import signal

    try:
        signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # main() called from a thread other than the main one: Python's default
        pass
    gc.set_threshold(*GC_THRESHOLDS)
    sys.unraisablehook = _interrupts_are_not_lost(sys.unraisablehook)


def _interrupts_are_not_lost(previous):
    """A ``sys.unraisablehook`` that sends a Ctrl-C or SIGTERM again when it was raised
    where Python cannot raise it (a gc callback, a ``__del__``: a library's — Dask's gc
    callback — runs after every collection).  There Python prints "Exception ignored" with
    a traceback and goes on as if nothing happened.  Sent again from another thread 10 ms
    later (a signal raised while the hook runs would be raised inside it, and lost again),
    it interrupts the main thread where it is then, and ends the command with its one
    line (were that another such place, the hook sends it again).  Anything else goes to
    ``previous``."""
    import signal
    import threading
    import time

    main = threading.main_thread().ident

    def _interrupt_soon(signum):
        time.sleep(0.01)  # once the hook has returned: an interrupt inside it is lost again
        signal.pthread_kill(main, signum)

    def hook(unraisable):
        exc = unraisable.exc_type
        if exc is not None and issubclass(exc, KeyboardInterrupt):
            signum = signal.SIGTERM if issubclass(exc, Terminated) else signal.SIGINT
            if signum == signal.SIGTERM:
                signal.signal(signal.SIGTERM, _on_sigterm)  # its handler had put the default back
            threading.Thread(target=_interrupt_soon, args=(signum,), daemon=True).start()
            return
        previous(unraisable)

    return hook


def _exiting() -> None:
    """Before the ``gradedge`` program exits: freeze the objects the gc tracks.  The
    interpreter's last collection would walk every object the imports made (0.1 s of
    the default run when it still imported scipy and trimesh) to free memory that the
    exit frees anyway; every file is closed and every worker joined by now."""
    import gc

    gc.freeze()


def _main(argv: list) -> int:
    from gradedge.experiments.cli.cli_helpers import printable  # what is echoed from input: no raw control bytes

    args = build_parser(_command_of(argv)).parse_args(argv)
    if getattr(args, "global_quiet", False) and hasattr(args, "quiet"):
        args.quiet = True  # -q before the command silences its progress bar too
    _configure_logging(getattr(args, "verbose", False), getattr(args, "global_quiet", False))
    _one_line_results_warnings()
    try:
        if getattr(args, "global_quiet", False) and not getattr(args, "prints_data", False):
            # errors only, as documented: what a command prints (tables, summaries, the
            # results folder) goes nowhere; its errors still reach stderr below.  A command
            # whose output is its data (config dump, list) still prints it
            import contextlib
            import os

            with open(os.devnull, "w", encoding="utf-8") as sink, contextlib.redirect_stdout(sink):
                return args.func(args)
        return args.func(args)
    except (ValueError, OSError) as exc:
        # Our error types (gradedge.GradedgeError: ConfigError, SceneError, PoseError,
        # ResultsError, LogError, ...) are ValueErrors with a message naming the file,
        # table, key or parameter; so are the argument checks raised here as ValueError.
        print(f"gradedge: error: {printable(exc)}", file=sys.stderr)
        return 2
    except ImportError as exc:
        # an optional dependency that is missing: one line, and the extra that brings it
        print(f"gradedge: error: {printable(_missing_dependency(args, exc))}", file=sys.stderr)
        return 2
    except Terminated:
        print("gradedge: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("gradedge: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - the one place a bug is reported, not hidden
        # Anything else is a bug of ours, not a user error: one line by default, the
        # traceback under -v.
        if getattr(args, "verbose", False):
            import traceback

            traceback.print_exc()
        print(f"gradedge: internal error (a bug, please report it): {type(exc).__name__}: {printable(exc)}"
              + ("" if getattr(args, "verbose", False) else "; run with -v for the traceback"), file=sys.stderr)
        return 3
