"""How many CPUs this process may use: the one count the harness's threads and worker
processes are sized by (association threads, figure and compare workers)."""

from __future__ import annotations

import os

__all__ = ["usable_cpus", "LOCAL_PROCESSES_PER_CPU", "check_local_processes"]

#: Worker processes on this machine (a local Dask cluster, ``compare``'s on a log) for each
#: usable CPU, at most: a few more than the cores keep them busy while some wait on I/O;
#: beyond that each only adds its memory (a cluster of 100,000 asked for by a typo grew
#: to gigabytes while it started, and a cluster that is starting cannot be stopped).
LOCAL_PROCESSES_PER_CPU = 4


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask on Linux, which a container
    or ``taskset`` may narrow), else the machine's count; at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


def check_local_processes(workers: int, flag: str = "--workers") -> int:
    """``workers`` when this machine may run that many worker processes (at most
    :data:`LOCAL_PROCESSES_PER_CPU` per usable CPU), else a ``ValueError`` naming
    ``flag``, the bound and the way past it (a cluster of several machines)."""
    bound = LOCAL_PROCESSES_PER_CPU * usable_cpus()
    if workers > bound:
        raise ValueError(f"{flag} {workers}: this machine runs at most {bound} worker processes "
                         f"({LOCAL_PROCESSES_PER_CPU} for each of its {usable_cpus()} usable CPUs); for more, start a "
                         "Dask cluster on several machines and give --scheduler ADDRESS")
    return workers
