"""Reading throughput on fr079, and end-to-end detection time over the whole log.

Usage: ``.venv/bin/python benchmarks/io.py [--log PATH] [--repeat N] [--detectors gradient,planar]``

Prints, for the CARMEN log (default ../shared/data/fr079/fr079.log, 3.2 MB, 1464
scans of 360 readings): the time to stream every scan through
``gradedge.io.CarmenReader`` (parse, REP 117 conversion, variance model, pose
pairing, Scan construction) as scans/s and MB/s — target: the whole log in under
1 s — then, for each detector, the time to read the log and run
``gradedge.detect_scan`` over every scan, with events per scan.  Best and median of
``--repeat`` runs; timings on a shared 2-core machine vary ±30 %.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

# Run as a script, this file's folder is sys.path[0]: drop it so that nothing here
# shadows a package (this very file is named like the stdlib's io).
_here = Path(__file__).resolve().parent
sys.path[:] = [q for q in sys.path if Path(q or ".").resolve() != _here]

import gradedge  # noqa: E402
import gradedge.io as gio  # noqa: E402

_DEFAULT_LOG = _here.parent.parent / "shared" / "data" / "fr079" / "fr079.log"


def _timed(fn, repeat):
    times, value = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - t)
    return min(times), statistics.median(times), value


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", type=Path, default=_DEFAULT_LOG)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--detectors", default="gradient,planar")
    args = ap.parse_args()

    size_mb = args.log.stat().st_size / 1e6

    def read():
        reader = gio.CarmenReader(args.log)
        count = sum(1 for _ in reader)
        return count, reader.stats

    best, median, (count, stats) = _timed(read, args.repeat)
    print(f"log: {args.log} ({size_mb:.2f} MB, {stats.lines} lines)")
    print(f"  {count} scans, {stats.readings} readings, {stats.no_return} no-returns -> +inf, "
          f"poses {stats.poses}, ignored {stats.ignored}")
    print(f"read: best {best:.3f} s, median {median:.3f} s  ->  {count / best:,.0f} scans/s, "
          f"{size_mb / best:.1f} MB/s  (target: whole log < 1 s: {'met' if best < 1.0 else 'MISSED'})")

    scans = list(gio.CarmenReader(args.log))
    for name in args.detectors.split(","):
        name = name.strip()

        def detect_only():
            return sum(len(gradedge.detect_scan(scan, detector=name).events) for scan in scans)

        def end_to_end():
            return sum(len(gradedge.detect_scan(scan, detector=name).events) for scan in gio.CarmenReader(args.log))

        d_best, d_median, events = _timed(detect_only, max(1, args.repeat // 2))
        e_best, e_median, _ = _timed(end_to_end, max(1, args.repeat // 2))
        print(f"{name:>9}: detect only best {d_best:.2f} s ({1e3 * d_best / count:.2f} ms/scan, "
              f"{count * 360 / d_best:,.0f} samples/s); read+detect best {e_best:.2f} s, median {e_median:.2f} s; "
              f"{events / count:.1f} events/scan")


if __name__ == "__main__":
    main()
