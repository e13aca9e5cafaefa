"""A real log: read it, detect on one scan, then the repeatability experiment over its windows.

    .venv/bin/python docs/examples/real_log.py --log ../shared/data/fr079/fr079.log [--detector gradient]
"""

import argparse

import gradedge as ge
import gradedge.io as gio
from gradedge.experiments.pipeline.experiment import run_experiment
from gradedge.experiments.run_config import load_run_config


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", required=True, help="a CARMEN log or a ROS bag with poses")
    ap.add_argument("--detector", default="gradient")
    ap.add_argument("--max-windows", type=int, default=10)
    args = ap.parse_args(argv)

    # 1. read: scans stream one at a time (REP 117: a no-return is +inf); sigma from the log
    sigma = ge.estimate_range_sigma(gio.open_scans(args.log), max_scans=200).sigma
    scan = next(iter(gio.open_scans(args.log, variance=gio.VarianceModel.constant(sigma))))
    detection = ge.detect_scan(scan, detector=args.detector)
    print(f"sigma {1000 * sigma:.1f} mm; scan 0: {len(scan)} samples, {detection.indices.size} features "
          f"({sorted({e.kind for e in detection.events})})")

    # 2. the experiment over windows of scans along the path, as `gradedge repeatability --log` runs it
    config = load_run_config(None, [f"detector.name={args.detector}", f"windows.max_windows={args.max_windows}"],
                             log=args.log)
    m = run_experiment(config).metrics()
    h = m["repeatability"]["headline"]
    print(f"{m['n_windows']} windows: kappa {h['kappa']:.3f} [{h['kappa_ci95'][0]:.3f}, {h['kappa_ci95'][1]:.3f}] "
          f"(rate {h['rate']:.2f}, chance {h['chance']:.2f}); paper's count "
          f"{m['paper_count']['found_from_all_poses']} from all {m['paper_count']['poses']} scans")


if __name__ == "__main__":
    main()
