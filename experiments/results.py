"""Self-describing results folders: ``<out>/<timestamp>_<name>/`` plus ``<out>/latest``.

Each folder holds the resolved ``config.toml``, ``metrics.json`` (deterministic: the
same config gives the same bytes), ``run.json`` (timings and versions, which vary),
``features.csv`` and the figures.

A folder is complete or absent (:class:`RunDir`): it is written under a hidden
temporary name, marked ``"complete": true`` in ``run.json``, renamed into place and
only then is ``latest`` re-pointed; a failed or interrupted run leaves neither a
folder nor a changed ``latest``.  A killed one (SIGKILL, a power cut) leaves its
hidden ``.tmp-<name>-<pid>-<hex>`` folder, which the next run into the same ``out``
removes once that process is gone (:func:`remove_stale`).
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import secrets
import socket
import shutil
import tempfile
import time
import warnings
from pathlib import Path

from gradedge.errors import GradedgeError

__all__ = ["RunDir", "make_run_dir", "ResultsWarning", "write_json", "write_run_json", "provenance",
           "ResultsError", "TMP_PREFIX", "incomplete", "require_complete", "remove_stale", "json_ready"]

#: The packages whose versions every run.json records.
DEPENDENCIES = ("numpy", "scipy", "pybullet", "trimesh", "matplotlib", "tqdm", "rosbags")


class ResultsError(GradedgeError):
    """The output folder cannot be created or written, or a folder read back is not a complete result."""


#: How the hidden folder a run writes into starts (``.tmp-<name>-<pid>-<hex>``); a folder
#: of that name is a run in progress or one that was killed, never a result.
TMP_PREFIX = ".tmp-"


def incomplete(run_dir: str | os.PathLike) -> str | None:
    """Why ``run_dir`` is not a complete result folder (one line), or None when it is.

    Complete: not a :data:`TMP_PREFIX` folder (one is renamed only after it was
    marked), and its ``run.json`` is a JSON object holding ``"complete": true``, which
    :meth:`RunDir.commit` writes last.  A folder holding only ``metrics.json``, or one a
    killed run left, is not complete.
    """
    run_dir = Path(run_dir)
    if run_dir.name.startswith(TMP_PREFIX) or run_dir.resolve().name.startswith(TMP_PREFIX):  # or a link to one
        return (f"{run_dir}: a run's temporary folder (in progress, or left by a killed run), "
                f"not a complete result")
    run_json = run_dir / "run.json"
    try:
        data = json.loads(run_json.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return f"{run_json}: missing; only a complete result (run.json with \"complete\": true) may be read"
    except OSError as exc:
        return f"{run_json}: cannot read it: {exc.strerror or exc}"
    except (ValueError, UnicodeDecodeError) as exc:
        return f"{run_json}: not valid JSON ({str(exc).splitlines()[0]}); not a complete result"
    if not isinstance(data, dict) or data.get("complete") is not True:
        return (f"{run_json}: expected \"complete\": true (written last by a finished run); "
                f"this result is incomplete")
    return None


#: A run's temporary folder: ``.tmp-<name>-<pid>-<8 hex digits>`` (:meth:`RunDir.__enter__`).
_TMP_NAME = re.compile(re.escape(TMP_PREFIX) + r".+-([0-9]+)-[0-9a-f]{8}")
#: In a temporary folder while it is written: the host and pid of the run writing it.
_OWNER = ".owner"


def _process_gone(pid: int) -> bool:
    """Whether no process ``pid`` runs on this host (one that exited and awaits its parent counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except (PermissionError, OverflowError, ValueError):
        return False  # another user's process, or a pid no process can have: not ours to judge
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2:][:1] in ("Z", "X")


def remove_stale(out: str | os.PathLike) -> list[Path]:
    """Remove the temporary folders in ``out`` that killed runs left; returns them.

    A folder is stale when its name is a run's temporary name, the process its name
    gives is gone, and it was made on this host (its owner file says so; one
    without the file, from a run killed as it began or from an older gradedge, is
    taken to be from this host).  A folder of a run that is still writing, here or
    on another host sharing ``out``, is left alone.
    """
    out = Path(out)
    removed = []
    try:
        entries = list(os.scandir(out))
    except OSError:
        return removed
    host = socket.gethostname()
    for entry in entries:
        match = _TMP_NAME.fullmatch(entry.name)
        if match is None or not entry.is_dir(follow_symlinks=False) or not _process_gone(int(match[1])):
            continue
        try:
            owner = json.loads((Path(entry.path) / _OWNER).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            owner = {}
        if isinstance(owner, dict) and owner.get("host", host) != host:
            continue
        shutil.rmtree(entry.path, ignore_errors=True)
        if not os.path.lexists(entry.path):
            removed.append(Path(entry.path))
    if removed:
        logging.getLogger(__name__).debug(f"removed {len(removed)} temporary folder(s) of killed runs in {out}: "
                                          + ", ".join(p.name for p in removed))
    return removed


def require_complete(run_dir: str | os.PathLike) -> Path:
    """``run_dir`` as a Path if it is a complete result (:func:`incomplete`), else a :class:`ResultsError`."""
    why = incomplete(run_dir)
    if why is not None:
        raise ResultsError(why)
    return Path(run_dir)


class ResultsWarning(UserWarning):
    """The results were written, but ``latest`` could not be pointed at them."""


def json_ready(value):
    """JSON cannot hold NaN or inf: they become null; numpy scalars become Python."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if hasattr(value, "tolist") and getattr(value, "ndim", 0) > 0:
        return json_ready(value.tolist())
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: Path, data) -> None:
    path.write_text(json.dumps(json_ready(data), indent=2) + "\n", encoding="utf-8")


def _git_commit() -> dict | None:
    """The checkout's commit and whether it has local changes, when run from one."""
    import subprocess

    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists():
        return None
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": bool(dirty)} if commit else None


def provenance() -> dict:
    """What produced a result: command line, gradedge version and kernel, git commit
    (from a checkout), Python, platform and the dependencies' versions."""
    import platform
    import sys
    from importlib import metadata

    import gradedge

    versions = {}
    for name in DEPENDENCIES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "command": list(sys.argv),
        "gradedge_version": gradedge.__version__,
        "kernel": gradedge.KERNEL,
        "git": _git_commit(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "dependencies": versions,
    }


def write_run_json(run_dir: Path, timings: dict, **extra) -> None:
    """``run.json``: :func:`provenance` and the run's timings (s); varies run to run,
    unlike ``metrics.json``."""
    write_json(Path(run_dir) / "run.json", {**provenance(), "timings_s": timings, **extra})
    if timings:
        logging.getLogger(__name__).debug(
            "timings: " + ", ".join(f"{k.removesuffix('_s')} {float(v):.3f} s" for k, v in timings.items()))


def _stamp() -> str:
    """The UTC timestamp that starts a results folder's name."""
    return time.strftime("%Y%m%d-%H%M%S", time.gmtime())


#: Characters a results folder's name keeps; any other becomes "_".  A plugin detector
#: is named ``module:Class``, and ":" (like "\\", "*", "?", '"', "<", ">", "|") is not
#: allowed in a Windows file name, nor welcome in a shell.
_NAME_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-+=,@")


def _safe_name(name: str) -> str:
    """``name`` as one portable path component: separators and other unsafe characters
    as "_", never empty or hidden (a leading "." gets "run" before it)."""
    name = "".join(c if c in _NAME_CHARS else "_" for c in str(name))
    if not name or name.startswith("."):
        name = "run" + name
    return name


def _fsync_dir(path: Path) -> None:
    """Flush a directory's entries (renames into it) to disk; best effort."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_tree(path: Path) -> None:
    """fsync every file under ``path``: a write error that the file system reports
    only on flush (a full disk, NFS) then fails the run instead of leaving a short file."""
    for root, _dirs, files in os.walk(path):
        for f in files:
            fd = os.open(os.path.join(root, f), os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        _fsync_dir(Path(root))


def _check_writable(out: Path) -> list[Path]:
    """Create ``out`` and write, flush and delete a probe file in it; a :class:`ResultsError` if that
    fails.  Returns the folders it created (``out`` and missing parents, deepest first)."""
    made = []
    for folder in (out, *out.parents):
        if folder.exists() or folder.is_symlink():
            break
        made.append(folder)
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=out)
        try:
            os.write(fd, b"probe\n")
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        _remove_empty(made)
        raise ResultsError(f"cannot write results to {out}: {exc.strerror or exc}") from None
    return made


def _remove_empty(folders) -> None:
    """Remove each of ``folders`` (deepest first) that is empty: what a failed run made, and
    nothing that another run has written into meanwhile (the first that is not empty, and
    so its parents, stays; one that a failed ``mkdir`` never made is passed over).  Two runs
    sharing a new ``--out`` may race here: the other's ``mkdir`` of its own folder in it
    then fails, in one line, and nothing is lost."""
    for folder in folders:
        if not os.path.lexists(folder):  # never made (or a name the system refused)
            continue
        try:
            folder.rmdir()
        except OSError:
            return


def _claim(out: Path, name: str) -> Path:
    """Create and return ``out/<stamp>_<name>`` (``-2``, ``-3``, ... if taken).

    ``os.mkdir`` is the lock: it fails on a name that exists, so two processes never get the same folder.
    """
    base = f"{_stamp()}_{name}"
    for suffix in range(1, 10_000):
        run = out / (base if suffix == 1 else f"{base}-{suffix}")
        try:
            run.mkdir()
            return run
        except FileExistsError:
            continue
        except OSError as exc:
            raise ResultsError(f"cannot create a results folder in {out}: {exc.strerror or exc}") from None
    raise ResultsError(f"cannot create a results folder in {out}: {base}-2 ... {base}-9999 all exist")


def _point_latest(out: Path, run: Path, link: str = "latest") -> str | None:
    """Point ``out/<link>`` (``latest``) at ``run`` atomically (a new symlink renamed over the old one).

    Returns None, or why the link was left as it is: a file or folder of that name that is not a
    symlink is never replaced; a file system without symlinks gets the results without it.
    """
    latest = out / link
    if os.path.lexists(latest) and not latest.is_symlink():
        return (f"{latest} is not a symlink; left it as it is (the results are in {run}; "
                f"move it away to have latest updated)")
    tmp = out / f".latest-{os.getpid()}-{secrets.token_hex(4)}"
    try:
        os.symlink(run.name, tmp)
    except OSError:
        return None  # no symlinks here: nothing to point
    try:
        if os.path.lexists(latest) and not latest.is_symlink():  # appeared meanwhile
            raise IsADirectoryError
        os.replace(tmp, latest)
    except OSError as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        return f"could not point {latest} at {run.name}: {exc.strerror or 'not a symlink'}"
    return None


class RunDir:
    """A results folder that is complete or absent: ``out/<UTC timestamp>_<name>/`` and ``out/latest``.

    >>> with RunDir("results", "small_gradient") as run:   # out checked: ResultsError if unwritable
    ...     result = compute()                             # nothing visible in out yet
    ...     write_everything(result, run.path)             # into out/.tmp-small_gradient-<pid>-<random>/
    >>> run.final                                          # out/20250101-120000_small_gradient

    Opening (the constructor) creates ``out`` and probes it with a temporary file, so an unwritable folder
    fails before any computation, and removes the temporary folders killed runs left there
    (:func:`remove_stale`).  ``__enter__`` makes the hidden temporary folder :attr:`path`, a sibling
    of the final one (same file system).  A clean exit calls :meth:`commit`: ``run.json`` gets
    ``"complete": true`` (written last, atomically), every file is flushed, the folder is renamed to a
    unique name (``os.mkdir`` claims it; ``-2``, ``-3`` … if taken) and only then ``latest`` is re-pointed
    (a new symlink ``os.replace``-d over it; a ``latest`` that is not a symlink is left alone, with a
    :class:`ResultsWarning`).  An exception or KeyboardInterrupt removes the temporary folder and leaves
    ``latest`` untouched.

    :attr:`name` may be changed before the commit (when the name is known only from the result).
    ``kind`` (a command's name, e.g. ``"repeatability"``) also points ``out/latest-<kind>`` at the
    folder: ``latest`` is the last run of any command, ``latest-repeatability`` the last
    repeatability run even after a ``compare`` or a ``report`` wrote into the same ``out``.
    """

    def __init__(self, out: str | os.PathLike, name: str, kind: str | None = None):
        if kind is not None and not re.fullmatch(r"[a-z0-9][a-z0-9_-]*", kind):
            raise ValueError(f"kind must be a command's name (lower-case letters, digits, - and _), got {kind!r}")
        self.out = Path(out)
        self.name = name
        self.kind = kind
        self.final: Path | None = None
        self._tmp: Path | None = None
        self._made = _check_writable(self.out)  # removed again, when empty, if the run fails
        remove_stale(self.out)

    @property
    def path(self) -> Path:
        """Where to write: the temporary folder while open, the final one after :meth:`commit`."""
        if self.final is not None:
            return self.final
        if self._tmp is None:
            raise ResultsError("the results folder is not open (use it in a with statement)")
        return self._tmp

    def __fspath__(self) -> str:
        return str(self.path)

    def __enter__(self) -> "RunDir":
        prefix = f".tmp-{_safe_name(self.name)}-{os.getpid()}-"
        for _ in range(100):
            tmp = self.out / (prefix + secrets.token_hex(4))
            try:
                tmp.mkdir()
                break
            except FileExistsError:
                continue
            except OSError as exc:
                raise ResultsError(f"cannot write results to {self.out}: {exc.strerror or exc}") from None
        else:
            raise ResultsError(f"cannot create a temporary folder in {self.out}")
        self._tmp = tmp
        try:  # who writes it: another host sharing out must not take it for stale (remove_stale)
            write_json(tmp / _OWNER, {"host": socket.gethostname(), "pid": os.getpid()})
        except OSError as exc:
            self.discard()
            raise ResultsError(f"cannot write results to {tmp}: {exc.strerror or exc}") from None
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None and self.final is None:
            try:
                self.commit()
            except BaseException:
                self.discard()
                raise
        elif exc_type is not None:
            self.discard()
        return False

    def discard(self) -> None:
        """Remove the temporary folder, and ``out`` (with its parents) when this run made it and
        it is empty: a run that failed or was interrupted leaves nothing."""
        if self._tmp is not None and self.final is None:
            shutil.rmtree(self._tmp, ignore_errors=True)
        self._tmp = None
        if self.final is None:
            _remove_empty(self._made)
            self._made = []

    def _mark_complete(self) -> None:
        run_json = self._tmp / "run.json"
        data = {}
        if run_json.exists():
            try:
                data = json.loads(run_json.read_text(encoding="utf-8"))
            except ValueError as exc:
                raise ResultsError(f"{run_json}: not valid JSON ({exc})") from None
        else:
            data = provenance()
        data["complete"] = True
        tmp = run_json.with_name(".run.json.tmp")
        write_json(tmp, data)
        os.replace(tmp, run_json)

    def commit(self) -> Path:
        """Mark complete, flush, rename into place and point ``latest`` at it; returns the final folder."""
        if self.final is not None:
            return self.final
        if self._tmp is None:
            raise ResultsError("the results folder is not open (use it in a with statement)")
        try:
            (self._tmp / _OWNER).unlink(missing_ok=True)  # only a folder in progress has an owner
            self._mark_complete()
            _fsync_tree(self._tmp)
        except OSError as exc:
            raise ResultsError(f"cannot write results to {self._tmp}: {exc.strerror or exc}") from None
        run = _claim(self.out, _safe_name(self.name))
        try:
            os.rename(self._tmp, run)  # onto the empty folder just claimed: atomic on POSIX
        except OSError as exc:
            try:
                run.rmdir()
            except OSError:
                pass
            raise ResultsError(f"cannot move the results into {run}: {exc.strerror or exc}") from None
        self.final, self._tmp = run, None
        _fsync_dir(self.out)
        for link in ("latest",) + ((f"latest-{self.kind}",) if self.kind else ()):
            problem = _point_latest(self.out, run, link)
            if problem:
                warnings.warn(problem, ResultsWarning, stacklevel=2)
        return run


def make_run_dir(out: str | Path, name: str) -> Path:
    """Create ``out/<UTC timestamp>_<name>/`` (unique) and point ``out/latest`` at it.

    Not atomic: the folder is visible (and ``latest`` on it) before anything is written.  Prefer
    :class:`RunDir`; kept for callers that write into a folder they are given.
    """
    out = Path(out)
    _check_writable(out)
    run = _claim(out, _safe_name(name))
    problem = _point_latest(out, run)
    if problem:
        warnings.warn(problem, ResultsWarning, stacklevel=2)
    return run
