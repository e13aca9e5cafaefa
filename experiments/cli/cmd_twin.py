"""``gradedge twin LOG``: a simulated twin of a posed real log, and the sim-to-real gap.

The even scans build the twin (:mod:`gradedge.experiments.twin`: map, mesh scene, sensor
preset, noise and dropout models); the odd scans are held out, and the gap on them goes
to ``twin.json`` in the run's folder, beside the scene (``twin_scene.toml``,
``twin_walls.ply``), the sensor preset (``twin_sensor.toml``), the fits
(``twin_fit.json``), the held-out poses (``poses.csv``) and the figure (``twin_scan.png``).
"""

from __future__ import annotations

import sys
from pathlib import Path

from gradedge.experiments.cli.cli_helpers import echo, fmt, log_arguments, read_options

__all__ = ["add_parser", "cmd_twin", "twin_run"]

def twin_run(path, folder: Path, read, resolution: float = 0.03, seed: int = 0, backend: str = "pybullet",
             settings=None, protocol: bool = True, max_scans: int | None = None, registered: bool = True):
    """Build the twin of ``path`` into ``folder`` and measure the gap; returns (twin, report)."""
    from gradedge.experiments.twin import detectors
    from gradedge.experiments.twin.build import build_twin
    from gradedge.experiments.twin.targets import MATCH_DETECTORS, targets

    twin = build_twin(path, folder, read, resolution, seed, backend, max_scans, registered, protocol=protocol)
    report = twin.report
    report["seed"] = seed
    report["detectors"] = detectors.feature_gap(twin.test, twin.test.ranges, twin.test_sim, seed=seed,
                                                dynamic=twin.dynamic)
    # what the real sensor itself reproduces of the detectors' features, for the match rates to read against
    report["floor"]["rendered"]["detectors"] = detectors.feature_floor(twin.test, twin.rendered, twin.test_sim,
                                                                       MATCH_DETECTORS, seed)
    report["match_ablation"] = detectors.sensor_ablation(twin, MATCH_DETECTORS, seed)
    if twin.registered_sim is not None:
        # how much of the match rates' gap the held-out poses' error is (a diagnostic, as the range's)
        at_reg = detectors.feature_gap(twin.test, twin.test.ranges, twin.registered_sim, seed=seed)
        report["range_gap"]["at_registered_poses"]["detectors"] = {
            name: {k: row[k] for k in ("match_rate_real_in_sim", "match_rate_sim_in_real", "features_ratio_sim_to_real")}
            for name, row in at_reg.items()}
    if protocol:
        pg = detectors.protocol_gap(twin.test, twin.test.ranges, twin.test_sim, settings=settings, seed=seed)
        for name, row in pg.pop("detectors").items():
            report["detectors"][name].update(row)
        report["protocol"] = pg.pop("protocol")
        report.update(pg)
    report["targets"] = targets(report)
    return twin, report


def _write(twin, report: dict, folder: Path, args) -> None:
    import csv

    from gradedge.experiments.config import dump_toml
    from gradedge.experiments.results import write_json, write_run_json

    write_json(folder / "twin.json", report)
    write_json(folder / "twin_fit.json", {"map": twin.walls.summary(), "sigma_fit": twin.noise.to_dict(),
                                          "dropout": twin.dropout.to_dict(), "mixed_returns": twin.mixed,
                                          "plane_residuals": report["plane_residuals"]})
    noise = twin.noise
    (folder / "twin_sensor.toml").write_text(dump_toml({
        "ladar": twin.preset,
        "range_noise": {"sigma0": noise.sigma0, "slope": noise.slope, "quantum": noise.quantum,
                        "tail_fraction": noise.tail_fraction, "tail_sigma": noise.tail_sigma},
        "dropout": {"patch": twin.dropout.patch, "miss_rate": twin.dropout.miss_rate,
                    "overall_rate": twin.dropout.overall},
        "mixed_returns": {"rate": twin.mixed["rate"]}}), encoding="utf-8")
    with open(folder / "poses.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["log_index", "x_m", "y_m", "heading_rad", "laser_x_m", "laser_y_m", "laser_heading_rad"])
        for k in range(len(twin.test)):
            w.writerow([int(twin.test.index[k]), *(repr(float(v)) for v in twin.test.poses[k]),
                        repr(float(twin.test.origins[k, 0])), repr(float(twin.test.origins[k, 1])),
                        repr(float(twin.test.headings[k]))])
    # every option of the run (a flag left at its default is written as that default)
    twin_table = {"log": str(Path(args.log).resolve()), "resolution": args.resolution, "seed": args.seed,
                  "backend": args.backend, "protocol": not args.no_protocol, "quick": bool(args.quick),
                  "register": not args.no_register, "figure": not args.no_figure, "lenient": bool(args.lenient),
                  "range_sigma": "auto" if args.range_sigma is None else args.range_sigma}
    twin_table.update({k: v for k, v in (("max_scans", args.max_scans), ("topic", args.topic),
                                          ("pose_topic", args.pose_topic)) if v is not None})
    (folder / "config.toml").write_text(dump_toml({"twin": twin_table}), encoding="utf-8")
    if not args.no_figure:
        from gradedge.experiments.twin.figure import twin_scan_view
        from gradedge.experiments.viz.twin_plot import plot_twin_scan

        fig = plot_twin_scan(twin_scan_view(twin, seed=args.seed))
        fig.savefig(folder / "twin_scan.png", dpi=110, metadata={"Software": None})
    write_run_json(folder, {})


def cmd_twin(args) -> int:
    from gradedge.experiments.pipeline.run import ProtocolSettings
    from gradedge.experiments.results import RunDir

    from gradedge.experiments.config import MAX_SEED

    if not 0 <= args.seed <= MAX_SEED:  # before the log is read, as the other commands check it
        raise ValueError(f"--seed: expected a whole number from 0 to 2**63 - 1, got {args.seed}")
    if not Path(args.log).exists():
        raise ValueError(f"{args.log}: no such file (expected a CARMEN log or a ROS bag with poses)")
    if args.max_scans is not None and args.max_scans < 4:
        raise ValueError(f"--max-scans {args.max_scans}: expected at least 4 (two halves of at least two posed scans)")
    settings = (ProtocolSettings(eps_m=(0.2,), counts=(20,), draws=30, bootstrap=200) if args.quick
                else ProtocolSettings())
    read = read_options(args, log=args.log)
    with RunDir(args.out, f"twin_{Path(args.log).stem}", kind="twin") as run:
        twin, report = twin_run(args.log, run.path, read, args.resolution, args.seed, args.backend, settings,
                                not args.no_protocol, args.max_scans, not args.no_register)
        _write(twin, report, run.path, args)
    r = report
    if r["log"].get("skipped"):
        print(f"gradedge: warning: {args.log}: {r['log']['skipped']} bad line(s) skipped (--lenient), listed in "
              f"twin.json (log.skipped_lines); every later scan moves between the halves", file=sys.stderr)
    echo(f"twin of {args.log}: {r['log']['build_scans']} scans build, {r['log']['test_scans']} held out; "
         f"{r['map']['walls']} walls")
    echo(f"returns: agreement {fmt(r['hit_agreement'], 3)}, balanced {fmt(r['balanced_hit_accuracy'], 3)}, "
         f"dropout AUC {fmt(r['dropout_auc'], 3)}; range residual median {fmt(r['range_residual_median_m'], 3)} m, "
         f"p90 {fmt(r['range_residual_p90_m'], 3)} m; sigma {r['sigma_fit']['sigma0_m'] * 1000:.1f} mm + "
         f"{r['sigma_fit']['slope_m_per_m'] * 1000:.2f} mm/m r")
    for name, row in r["detectors"].items():
        echo(f"  {name:<11} features/scan real {row['features_per_scan_real']:.1f} sim {row['features_per_scan_sim']:.1f}"
             f", match {fmt(row['match_rate_real_in_sim'])}/{fmt(row['match_rate_sim_in_real'])}"
             + (f", kappa real {fmt(row['kappa_real'])} sim {fmt(row['kappa_sim'])}" if "kappa_real" in row else ""))
    if "kendall_tau" in r:
        lo, hi = r["kendall_tau_ci95"]
        echo(f"kendall tau {fmt(r['kendall_tau'])} [{fmt(lo)}, {fmt(hi)}]")
    echo(f"-> {run.final / 'twin.json'}")
    return 0


def add_parser(subparsers):
    """Register ``gradedge twin LOG``."""
    p = subparsers.add_parser("twin", help="build a simulated twin of a posed real log (even scans) and measure "
                                           "the sim-to-real gap on the held-out odd scans")
    p.add_argument("log", help="a CARMEN log or ROS bag whose scans have poses")
    p.add_argument("--out", default="results", help="results folder (default results/)")
    p.add_argument("--resolution", type=float, default=0.03, help="map cell size (m, 0.005-1, default 0.03)")
    p.add_argument("--seed", type=int, default=0, help="seed of the twin's noise and dropouts (default 0)")
    p.add_argument("--backend", default="pybullet", choices=["pybullet", "embree"], help="ray casting")
    p.add_argument("--max-scans", type=int, help="read at most this many scans")
    p.add_argument("--quick", action="store_true", help="the protocol's headline cell only, 30 draws, 200 "
                                                        "bootstrap resamples (the default: its full table)")
    p.add_argument("--no-protocol", action="store_true", help="no kappa and no ranking (default: the protocol "
                                                              "scores both halves)")
    p.add_argument("--no-register", action="store_true", help="map the build scans at the log's poses as they are "
                                                              "(default: registered to a first map, then mapped again)")
    p.add_argument("--no-figure", action="store_true", help="no twin_scan.png")
    g = p.add_argument_group("logs and bags")
    log_arguments(g)
    p.set_defaults(func=cmd_twin)
    return p
