"""The Dask side of a sweep: the client (:func:`open_client`), the local cluster, TLS settings.

A local cluster opens only the ports it needs to talk to its workers, on 127.0.0.1:
the scheduler's and each worker's (and nanny's) comm port, all chosen by the system.
Dask's schedulers and workers also start an HTTP server whatever their
``dashboard_address`` says (``distributed.node.ServerNode.start_http_server``: with
``dashboard_address=None`` the scheduler falls back to port 8787, each worker to a
free port), which serves metrics and health routes; here none is started unless a
dashboard is asked for (``dashboard``).

Dask's messages are pickles, and a scheduler accepts any client that reaches it: on
anything but a trusted network, give TLS settings (:func:`load_security`).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import ssl
import sys
import threading
import time
from contextlib import ExitStack, contextmanager
from pathlib import Path

import distributed

from gradedge.errors import GradedgeError
from gradedge.experiments.config import read_toml
from gradedge.experiments.cpus import check_local_processes
from gradedge.experiments.tools.sweep.spec import SweepError

__all__ = ["open_client", "load_security", "local_cluster", "ClusterStartError", "SECURITY_FIELDS", "CONNECT_TIMEOUT",
           "INTERRUPT_GRACE_S"]


#: The keys of a ``--security`` file's ``[security]`` table: the fields of
#: :class:`distributed.Security` (paths to PEM files, a cipher string, the minimum TLS
#: version as "1.2" or "1.3", and whether encryption is required).
SECURITY_FIELDS = ("require_encryption", "tls_ca_file", "tls_ciphers", "tls_min_version", "tls_client_cert",
                   "tls_client_key", "tls_scheduler_cert", "tls_scheduler_key", "tls_worker_cert", "tls_worker_key")


#: How long :func:`open_client` tries to reach a ``scheduler`` before it gives up with
#: an :class:`OSError` (a Dask duration).
CONNECT_TIMEOUT = "20s"

_TLS_VERSIONS = {"1.2": ssl.TLSVersion.TLSv1_2, "1.3": ssl.TLSVersion.TLSv1_3}


def load_security(path) -> distributed.Security:
    """A :class:`distributed.Security` from the ``[security]`` table of a TOML file.

    File paths are taken relative to the file's folder and must exist; unknown keys
    and wrong types are a :class:`SweepError` naming the file and key.  Encryption is
    required unless ``require_encryption = false`` is written.
    """
    path = Path(path)
    data = read_toml(path)
    if set(data) != {"security"} or not isinstance(data["security"], dict):
        raise SweepError("expected one table, [security], with the fields of distributed.Security", file=str(path))
    kwargs = {}
    for key, value in data["security"].items():
        if key not in SECURITY_FIELDS:
            raise SweepError(f"unknown key; expected one of {', '.join(SECURITY_FIELDS)}", file=str(path),
                             table="security", key=key)
        if key == "require_encryption":
            if not isinstance(value, bool):
                raise SweepError(f"expected true or false, got {value!r}", file=str(path), table="security", key=key)
        elif key == "tls_min_version":
            if value not in _TLS_VERSIONS:
                raise SweepError(f"expected \"1.2\" or \"1.3\", got {value!r}", file=str(path), table="security",
                                 key=key)
            value = _TLS_VERSIONS[value]
        elif not isinstance(value, str) or not value:
            raise SweepError(f"expected a string, got {value!r}", file=str(path), table="security", key=key)
        elif key != "tls_ciphers":
            file = (path.parent / value).resolve()
            if not file.is_file():
                raise SweepError(f"no such file: {file}", file=str(path), table="security", key=key)
            value = str(file)
        kwargs[key] = value
    kwargs.setdefault("require_encryption", True)
    return distributed.Security(**kwargs)


#: How long (s) a failed start of a local cluster waits for an interrupt that may have
#: caused it (:func:`_starting_quietly`).
INTERRUPT_GRACE_S = 0.5


class ClusterStartError(GradedgeError):
    """A local cluster that did not start (its workers failed, a port, the machine's limits)."""


def _ignore_ctrl_c_in_a_worker() -> None:
    """In a worker process (a multiprocessing child, its main thread): SIGINT ignored.

    A Ctrl-C at the terminal reaches the whole process group; the workers need not act
    on it (the sweep's own process stops them as it stops) and would each print a
    KeyboardInterrupt traceback.  Run when a worker unpickles its worker class, which
    imports this module before the worker's event loop starts (asyncio then installs no
    SIGINT handler of its own, as it finds SIGINT not at its default)."""
    if multiprocessing.parent_process() is not None and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


_ignore_ctrl_c_in_a_worker()


# --------------------------------------------------------------------------- no HTTP servers
class _NoHTTP:
    """A Dask server that starts no HTTP server (the module docstring says why)."""

    def start_http_server(self, routes, dashboard_address, default_port=0, ssl_options=None):
        self.http_server = None


class _Scheduler(_NoHTTP, distributed.Scheduler):
    pass


class _Worker(_NoHTTP, distributed.Worker):
    def __init__(self, *args, **kwargs):
        _ignore_ctrl_c_in_a_worker()  # already so, unless the module came in another way
        super().__init__(*args, **kwargs)


class _Nanny(distributed.Nanny):
    """A nanny whose worker process runs :class:`_Worker` (LocalCluster cannot say so:
    its own ``worker_class`` argument is the nanny's class)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("worker_class", _Worker)
        super().__init__(*args, **kwargs)


def local_cluster(workers: int, security: distributed.Security | None = None, dashboard: str | None = None):
    """A cluster of ``workers`` processes of one thread each on 127.0.0.1, as
    :class:`distributed.LocalCluster` would start it, but with no HTTP server unless
    ``dashboard`` (``host:port``) is given; TLS when ``security`` requires it."""
    from distributed.worker_memory import parse_memory_limit

    security = security if security is not None else distributed.Security()
    common = {"host": "127.0.0.1", "security": security,
              "protocol": "tls://" if security.require_encryption else "tcp://"}
    scheduler = {"cls": _Scheduler if dashboard is None else distributed.Scheduler,
                 "options": {**common, "port": 0, "dashboard": dashboard is not None,
                             "dashboard_address": dashboard}}
    worker = {"cls": _Nanny, "options": {**common, "nthreads": 1, "dashboard": False, "dashboard_address": None,
                                         "silence_logs": logging.ERROR,
                                         "memory_limit": parse_memory_limit("auto", 1, workers,
                                                                         logger=logging.getLogger(__name__))}}
    return distributed.SpecCluster(scheduler=scheduler, workers={i: worker for i in range(workers)},
                                   security=security, silence_logs=logging.ERROR)


@contextmanager
def open_client(workers: int = 2, scheduler: str | None = None, security: distributed.Security | None = None,
                dashboard: str | None = None, worker_log=None):
    """A Dask client: to ``scheduler`` (``tcp://host:port`` or ``tls://host:port``)
    when given, else to :func:`local_cluster` of ``workers`` processes; yields None
    for ``workers == 0`` (run in this process).

    ``worker_log`` (a path): where a local cluster's worker processes write what they
    print (appended; None: this process's stderr).  An interrupt while the cluster
    starts (:func:`_starting_quietly`) is raised once it has started."""
    if scheduler is None and workers == 0:
        yield None
        return
    if scheduler is not None:
        with distributed.Client(scheduler, timeout=CONNECT_TIMEOUT, security=security) as client:
            yield client
        return
    if workers < 0:
        raise ValueError(f"--workers must be >= 0, got {workers}")
    check_local_processes(workers)
    with ExitStack() as stack:
        with _starting_quietly(worker_log):
            cluster = stack.enter_context(local_cluster(workers, security, dashboard))
            client = stack.enter_context(distributed.Client(cluster, security=security))
        yield client


@contextmanager
def _starting_quietly(worker_log):
    """While a local cluster starts: SIGINT and SIGTERM noted, not acted on, and raised
    (as this process's own handlers raise them) once the start is done, so that the
    cluster is then closed as on any interrupt — a half-started one cannot be, and
    Dask's own exit hook would then fail on it with a traceback; and this process's
    stderr sent to ``worker_log`` (when given), so that the worker processes spawned
    meanwhile inherit it: a Ctrl-C at the terminal reaches every process of the group,
    and a worker still importing its modules would print a KeyboardInterrupt traceback
    (later it ignores SIGINT: :func:`_ignore_ctrl_c_in_a_worker`).  Main thread only."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    noted = []
    old = {sig: signal.signal(sig, lambda signum, frame: noted.append(signum))
           for sig in (signal.SIGINT, signal.SIGTERM)}
    saved, failed = None, None
    try:
        if worker_log is not None:
            Path(worker_log).parent.mkdir(parents=True, exist_ok=True)
            sys.stderr.flush()
            saved = os.dup(2)
            fd = os.open(worker_log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
            os.dup2(fd, 2)
            os.close(fd)
        try:
            yield
        except (OSError, RuntimeError, TimeoutError) as exc:  # a start that failed (anything else is a bug)
            failed = exc
            # A worker that took a Ctrl-C as it started fails the start; the same Ctrl-C
            # reaches this process too, but its handler runs only when the main thread next
            # runs Python code (the kernel may hand the signal to another thread), which can
            # be after the failure it caused: give it a moment before the failure counts.
            deadline = time.monotonic() + INTERRUPT_GRACE_S
            while not noted and time.monotonic() < deadline:
                time.sleep(0.01)
    finally:
        if saved is not None:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
        for sig, handler in old.items():
            # None: a handler not set from Python (an embedding's); the default is all we can put back
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)
    for sig in noted:
        # the first interrupt acted on, as this process's own handler would have: a worker
        # that took the same Ctrl-C while it started fails the start, and the interrupt,
        # not that failure, is what happened
        handler = old[sig]
        if callable(handler):
            handler(sig, None)
        elif handler in (signal.SIG_DFL, None):
            signal.raise_signal(sig)
    if failed is not None:
        # a cluster that cannot start is this machine's trouble, not a bug: one line, exit 2
        raise ClusterStartError(f"the local Dask cluster did not start: {type(failed).__name__}: {failed}"
                                + (f" (its workers' output: {worker_log})" if worker_log is not None else "")) \
            from failed
