"""The per-feature protocol's cost against the run it scores.  Prints; asserts nothing.

    python benchmarks/protocol.py [--repeats 3] [--scene-repeats 1] [--log ../shared/data/fr079/fr079.log]
                                  [--no-log] [--reference]

For ``paper_outdoor`` (its five poses, ``--scene-repeats`` noise realisations as windows;
one by default) and the real log fr079 (65 windows; skipped if absent or with
``--no-log``), the gradient filter, best of ``--repeats``:

1. the run without the protocol: :func:`gradedge.experiments.pipeline.run.run` with an
   empty table (frames, detection, truth, the paper's count);
2. :func:`gradedge.experiments.scoring.protocol.score` alone on the run's windows: the
   full table (5 radii × 5 counts, 200 chance draws a cell, 1,000 bootstrap resamples),
   and the headline cell alone;
3. the whole run with the full table;

each as seconds and as a ratio to 1 timed in the same process.  ``--reference`` adds
the full table on the pure-Python path (:data:`protocol.KERNEL` ``= "python"``; on fr079
about two minutes).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

# benchmarks/sim.py would shadow the sim package: drop this folder from the path.
HERE = Path(__file__).resolve().parent
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]

import gradedge.scenes as scenes  # noqa: E402
from gradedge.experiments.config import DetectorConfig  # noqa: E402
from gradedge.experiments.pipeline.run import PROTOCOL_STREAM, ProtocolSettings, frame_features, run  # noqa: E402
from gradedge.experiments.scoring import protocol  # noqa: E402
from gradedge.experiments.sources.frames import LogSource, SceneSource  # noqa: E402

FR079 = HERE.parents[1] / "shared" / "data" / "fr079" / "fr079.log"


def _best(fn, repeats: int) -> float:
    """Best wall time (s) of ``repeats`` calls of ``fn``."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _windows(source, detector) -> list:
    """The run's windows as the protocol sees them (what ``run`` scores), fresh views each."""
    out = []
    for window in source.windows():
        views = []
        for frame, vis in zip(window.frames, window.visible):
            ff = frame_features(frame, detector, 0)
            views.append(protocol.ScanView(frame.points, ff.candidates, vis, ff.index, ff.strength, ff.free,
                                           frame.pose, ff.places))
        out.append(views)
    return out


def _score(windows, settings: ProtocolSettings):
    # fresh neighbour caches: each call computes its own, as a run does
    import dataclasses

    fresh = [[dataclasses.replace(v, _neighbours={}) for v in win] for win in windows]
    return protocol.score(fresh, [0, PROTOCOL_STREAM], settings.eps_m, settings.counts, settings.draws,
                          settings.bootstrap)


def _case(label: str, make_source, repeats: int, reference: bool) -> None:
    detector = DetectorConfig("gradient")
    without = ProtocolSettings(eps_m=(), counts=())
    full = ProtocolSettings()
    headline = ProtocolSettings(eps_m=(protocol.HEADLINE_EPS_M,), counts=(protocol.HEADLINE_COUNT,))
    windows = _windows(make_source(), detector)
    t_without = _best(lambda: run(make_source(), detector, without), repeats)
    t_full = _best(lambda: _score(windows, full), repeats)
    t_head = _best(lambda: _score(windows, headline), repeats)
    t_run = _best(lambda: run(make_source(), detector, full), repeats)
    print(f"{label} ({len(windows)} window{'s' if len(windows) > 1 else ''}, {sum(map(len, windows))} scans), "
          f"best of {repeats}:")
    print(f"   1. the run without the protocol     {t_without:8.3f} s   1")
    print(f"   2. score(), the full table          {t_full:8.3f} s   {t_full / t_without:6.2f}")
    print(f"      score(), the headline cell alone {t_head:8.3f} s   {t_head / t_without:6.2f}")
    print(f"   3. the run with the full table      {t_run:8.3f} s   {t_run / t_without:6.2f}")
    if reference:
        kernel = protocol.KERNEL
        protocol.KERNEL = "python"
        try:
            t_ref = _best(lambda: _score(windows, full), 1)
        finally:
            protocol.KERNEL = kernel
        print(f"      score(), full table, pure Python {t_ref:8.3f} s   {t_ref / t_without:6.2f}"
              f"   ({t_ref / t_full:.1f}x the compiled path)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scene-repeats", type=int, default=1, help="noise realisations of paper_outdoor (windows)")
    ap.add_argument("--log", type=Path, default=FR079)
    ap.add_argument("--no-log", action="store_true", help="skip the real log")
    ap.add_argument("--reference", action="store_true", help="time the pure-Python path's full table too")
    args = ap.parse_args()
    print(f"protocol path: {protocol.KERNEL}; load average {os.getloadavg()[0]:.1f} "
          "(2-core machine timings vary with load: read the ratios)")
    scene = scenes.load("paper_outdoor")
    _case("paper_outdoor", lambda: SceneSource(scene, repeats=args.scene_repeats), args.repeats, args.reference)
    if args.no_log:
        return
    if not args.log.exists():
        print(f"fr079: skipped ({args.log} not found)")
        return
    _case("fr079", lambda: LogSource(str(args.log)), args.repeats, args.reference)


if __name__ == "__main__":
    main()
