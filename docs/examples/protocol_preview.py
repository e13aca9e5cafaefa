"""The per-feature repeatability protocol through the one pipeline, from Python.

Runs the paper's filter and its rivals on a scene (noise realisations as windows) or a
real log (windows of scans along its path), and prints, per detector, the protocol's
headline — rate, chance, κ with its 95 % interval — the own-feature truth of a
simulated scene (recall by truth class: jumps, creases), and κ's paired difference
against the paper's filter.

    .venv/bin/python docs/examples/protocol_preview.py --scene built_up
    .venv/bin/python docs/examples/protocol_preview.py --log ../shared/data/fr079/fr079.log
    .venv/bin/python docs/examples/protocol_preview.py --scene outdoor_3d --sensor vlp16
"""

import argparse
import time

import gradedge.scenes as scenes
import gradedge.sim as sim
from gradedge.sim.world import embree_available
from gradedge.experiments.config import DetectorConfig
from gradedge.experiments.pipeline.oracle import Oracle
from gradedge.experiments.pipeline.run import ProtocolSettings, run
from gradedge.experiments.scoring.protocol import paired_difference
from gradedge.experiments.sources.frames import LogSource, SceneSource
from gradedge.experiments.sources.log_config import WindowConfig


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--scene", default="built_up")
    src.add_argument("--log")
    ap.add_argument("--sensor", help="a multi-beam preset (vlp16, os1_64, ...): the run is 3-D")
    ap.add_argument("--repeats", type=int, default=8, help="noise realisations of a scene (windows)")
    ap.add_argument("--max-windows", type=int, default=None, help="windows of a log")
    ap.add_argument("--draws", type=int, default=100)
    ap.add_argument("--detectors", default="gradient,range_jump,breakpoint,planar,random,null")
    args = ap.parse_args(argv)
    settings = ProtocolSettings(eps_m=(0.2,), counts=(20,), draws=args.draws, bootstrap=1000)

    def source():
        if args.log:
            return LogSource(args.log, windows=WindowConfig(max_windows=args.max_windows))
        sensor = sim.sensor_preset(args.sensor, sensor_height=1.8) if args.sensor else None
        return SceneSource(scenes.load(args.scene), sensor, repeats=args.repeats,
                           backend="embree" if args.sensor and embree_available() else "pybullet")

    names = args.detectors.split(",")
    detectors = [DetectorConfig(n) for n in names]
    if not args.log and not args.sensor:
        detectors.append(Oracle())
    results = {}
    print(f"{'detector':12s} {'own/scan':>8s} {'rate':>6s} {'chance':>6s} {'kappa':>7s} {'95 % interval':>17s}"
          f" {'recall: jump':>12s} {'crease':>6s} {'kappa - gradient [95 %]':>26s}")
    for det in detectors:
        t0 = time.perf_counter()
        r = run(source(), det, settings)
        results[det.name] = r
        m = r.metrics()
        h = m["repeatability"]["headline"]
        own = (m["truth"] or {}).get("own") or {}
        by = own.get("by_truth_class", {})

        def rec(k):
            v = by.get(k, {}).get("recall")
            return "—" if v is None else f"{v:.2f}"

        if h["kappa"] is None:
            line = f"{det.name:12s} {m['own_features_per_scan']:8.1f}  no features"
        else:
            lo, hi = h["kappa_ci95"]
            line = (f"{det.name:12s} {m['own_features_per_scan']:8.1f} {h['rate']:6.3f} {h['chance']:6.3f} "
                    f"{h['kappa']:7.3f} [{lo:6.3f}, {hi:6.3f}] {rec('jump'):>12s} {rec('crease'):>6s}")
            if det.name != "gradient" and "gradient" in results and results["gradient"].score.headline()["kappa"]:
                d = paired_difference(results["gradient"].score, r.score, seed=[1])
                if d["kappa_diff"] is not None:
                    line += f"   {-d['kappa_diff']:+.3f} [{-d['ci95_high']:+.3f}, {-d['ci95_low']:+.3f}]"
        print(line + f"   ({time.perf_counter() - t0:.1f} s)", flush=True)


if __name__ == "__main__":
    main()
