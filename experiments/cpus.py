"""How many CPUs this process may use: the one count the harness's threads and worker
processes are sized by (association threads, figure and compare workers)."""

from __future__ import annotations

import os

__all__ = ["usable_cpus"]


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask on Linux, which a container
    or ``taskset`` may narrow), else the machine's count; at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1
