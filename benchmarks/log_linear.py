"""Is a log run's cost linear in the log?  The shared log against itself ten times over.

Usage: ``.venv/bin/python benchmarks/log_linear.py [--log LOG] [--copies 10]``

The log's scans are written twice into a temporary folder with
:func:`gradedge.io.write_carmen`: once as they are, once ``--copies`` times over, each
copy's timestamps moved past the last one's (so the long log is a log, not one scan
repeated at a time).  ``gradedge -q repeatability --log ... --no-figures`` runs on each in a
fresh process, and the ratio of their wall times is printed against the number of copies
(the issue's bound: at most 11× for ten), with the load average before and after, and
the ratio of their peak RSS (a run streams its log: the ten copies should need no more
memory than one).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_here = Path(__file__).resolve().parent
sys.path[:] = [q for q in sys.path if Path(q or ".").resolve() != _here]

FR079 = Path(__file__).resolve().parents[2] / "shared" / "data" / "fr079" / "fr079.log"


def main() -> None:
    import gradedge.io as gio

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", type=Path, default=Path(os.environ.get("GRADEDGE_FR079") or FR079))
    ap.add_argument("--copies", type=int, default=10)
    args = ap.parse_args()
    scans = list(gio.open_scans(args.log))
    t0, t1 = scans[0].meta["timestamp"], scans[-1].meta["timestamp"]
    span = t1 - t0 + 1.0
    gradedge = str(Path(sys.executable).with_name("gradedge"))
    print(f"{args.log.name}: {len(scans)} scans; load {os.getloadavg()[0]:.2f} before")
    times, peaks = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for copies in (1, args.copies):
            path = Path(tmp) / f"x{copies}.log"
            gio.write_carmen(path, (dataclasses.replace(s, meta={**s.meta, "timestamp": s.meta["timestamp"] + c * span})
                                    for c in range(copies) for s in scans), no_return_code=scans[0].range_max)
            t = time.perf_counter()
            proc = subprocess.Popen([gradedge, "-q", "repeatability", "--log", str(path), "--no-figures",
                                     "--out", str(Path(tmp) / f"r{copies}")])
            _, status, usage = os.wait4(proc.pid, 0)
            times[copies] = time.perf_counter() - t
            if os.waitstatus_to_exitcode(status):
                raise SystemExit(f"the run on {path.name} failed")
            peaks[copies] = usage.ru_maxrss / 1024.0
            print(f"  {copies:3d} cop{'y' if copies == 1 else 'ies'}: {times[copies]:.2f} s, {peaks[copies]:.0f} MiB peak")
    ratio = times[args.copies] / times[1]
    print(f"{args.copies} copies cost {ratio:.2f}x one (bound {args.copies + 1}x), peak memory "
          f"{peaks[args.copies] / peaks[1]:.2f}x; load {os.getloadavg()[0]:.2f} after")


if __name__ == "__main__":
    main()
