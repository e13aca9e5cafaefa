"""Exact geometry used by several tests (rays against line segments and polygons), the
number of examples a property test draws, and a Dask cluster in processes of its own."""

import json
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager

import numpy as np

#: ``GRADEDGE_FUZZ_SCALE``: how many times its usual number of examples each property test
#: draws (1 in the suite; ``make fuzz`` sets more, with random examples).
FUZZ_SCALE = int(os.environ.get("GRADEDGE_FUZZ_SCALE", "1"))
if FUZZ_SCALE < 1:
    raise ValueError(f"GRADEDGE_FUZZ_SCALE={FUZZ_SCALE}: expected a whole number >= 1")


def examples(n: int) -> int:
    """``max_examples`` for a property test that draws ``n`` in the suite."""
    return n * FUZZ_SCALE


def ray_polygon(vertices, origin, bearings, closed=True):
    """Exact range from ``origin`` along each bearing to the nearest polygon edge.

    vertices : (m, 2) float; origin : (2,) float; bearings : (n,) float (rad).
    Returns (n,) float, +inf where no edge is hit.
    """
    vertices = np.asarray(vertices, float)
    origin = np.asarray(origin, float)
    d = np.column_stack([np.cos(bearings), np.sin(bearings)])
    out = np.full(bearings.shape, np.inf)
    ends = np.roll(vertices, -1, axis=0) if closed else vertices[1:]
    for a, b in zip(vertices if closed else vertices[:-1], ends):
        e = b - a
        w = a - origin
        den = -d[:, 0] * e[1] + d[:, 1] * e[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (-w[0] * e[1] + w[1] * e[0]) / den
            u = (d[:, 0] * w[1] - d[:, 1] * w[0]) / den
        hit = (t > 0) & (u >= 0) & (u <= 1) & (t < out)
        out = np.where(hit, t, out)
    return out


def plane_ranges(distance, normal_angle, bearings):
    """Ranges to the infinite line {p : p·n = distance}, n at ``normal_angle``; +inf if missed."""
    c = np.cos(bearings - normal_angle)
    with np.errstate(divide="ignore"):
        r = distance / c
    return np.where(c > 0, r, np.inf)


def python_m(module, *args):
    """``python -m module args`` in a session of its own (so that :func:`stop` ends its children too)."""
    return subprocess.Popen([sys.executable, "-m", module, *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)


def stop(proc):
    """End ``proc`` (of :func:`python_m`) and its process group: SIGTERM, then SIGKILL."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)  # the worker's nanny and its child too
            proc.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(timeout=5)


@contextmanager
def dask_processes(folder, workers: int = 2):
    """The address (``tcp://127.0.0.1:port``) of a Dask scheduler with ``workers``
    single-threaded workers, each in a process of its own, as a cluster is run (``dask
    scheduler``, ``dask worker``); its scheduler file in ``folder``; stopped on exit."""
    sched_file = folder / "scheduler.json"
    procs = []
    try:
        procs.append(python_m("distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
                              "--no-dashboard", "--scheduler-file", str(sched_file)))
        deadline = time.monotonic() + 30
        while not sched_file.exists() or not sched_file.read_text().strip():
            assert time.monotonic() < deadline, "dask scheduler did not start"
            assert procs[0].poll() is None, "dask scheduler exited"
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        procs.append(python_m("distributed.cli.dask_worker", address, "--nthreads", "1", "--nworkers", str(workers),
                              "--host", "127.0.0.1", "--no-dashboard"))
        from gradedge.experiments.tools.sweep.cluster import open_client

        with open_client(scheduler=address) as client:
            client.wait_for_workers(workers, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            stop(p)
