"""The twin of a log, end to end: map and models from the even scans, the gap on the odd ones.

:func:`build_twin` computes; it writes only the scene (mesh and TOML) into the folder it
is given, since the gap is measured by casting that very scene file as the loader reads it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gradedge.experiments.twin import fit, gap
from gradedge.experiments.twin.logscans import read_log, range_quantum
from gradedge.experiments.twin.map import SCAN_HEIGHT, build_map, check_resolution, ladar_preset, register, write_scene

__all__ = ["Twin", "build_twin"]


@dataclass(eq=False)
class Twin:
    """What :func:`build_twin` computed: the halves, the map, the models, the twin's ranges and the gap."""

    build: object            # LogScans, even scans
    test: object             # LogScans, odd scans
    walls: object            # WallMap
    scene_path: Path
    preset: dict
    noise: fit.NoiseFit
    dropout: fit.DropoutModel
    test_cast: fit.Cast
    test_sim: np.ndarray     # (N, n) the twin's ranges at the test poses
    p_drop: np.ndarray       # (N, n) dropout probability of the test beams
    report: dict = field(default_factory=dict)
    mixed: dict = field(default_factory=dict)
    registered_sim: np.ndarray | None = None  # (N, n) the twin at the test scans' registered poses (a diagnostic)
    rendered: list = field(default_factory=list)  # gap.rendered_pairs(test, build): the real-vs-real floor's scans
    dynamic: np.ndarray | None = None  # (N, n) bool, gap.dynamic_beams of the test half


def _check_protocol_windows(path, test) -> None:
    """A ``ValueError`` naming the log when its held-out scans give the protocol no window
    (:func:`~gradedge.experiments.sources.log_windows.choose_windows`, the log defaults)."""
    from gradedge.experiments.sources.log_config import WindowConfig
    from gradedge.experiments.sources.log_windows import choose_windows

    windows = WindowConfig()  # protocol_gap's, a log's defaults
    xy = np.asarray(test.poses, dtype=np.float64)[:, :2]
    if not choose_windows(xy, windows.spacing, windows.window):
        travel = float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0
        raise ValueError(f"{path}: its held-out half ({len(xy)} scans over {travel:.2f} m of travel) gives the "
                         f"protocol no window of {windows.window} scans >= {windows.spacing:g} m apart: give a "
                         f"longer log, or --no-protocol")


def build_twin(path, folder: Path, read=None, resolution: float = 0.03, seed: int = 0, backend: str = "pybullet",
               max_scans: int | None = None, registered: bool = True, protocol: bool = False) -> Twin:
    """Map, fit and measure the twin of the log at ``path``; the scene files go into ``folder``.

    ``registered``: the build scans are registered to a first map and mapped again
    (:func:`~gradedge.experiments.twin.map.register`); the held-out scans keep the log's
    poses for every headline number, and are registered only for the diagnostic
    ``range_gap.at_registered_poses`` (how much of the gap their poses' error is).
    ``protocol``: the held-out half is to be scored by the protocol: a half that gives it no
    window is refused before the map is made."""
    import gradedge.sim as sim
    from gradedge.scenes import load

    check_resolution(resolution)  # an argument: before the log is read
    scans = read_log(path, read, max_scans=max_scans)
    build, test = scans.halves()
    if protocol:
        _check_protocol_windows(path, test)
    walls = build_map(build, resolution)
    if len(walls) == 0:
        raise ValueError(f"{path}: the even scans map no wall (no cell has three returns about it)")
    registration = None
    if registered:
        build, corr = register(build, walls)
        walls = build_map(build, resolution)
        registration = _corrections(corr)
    scene_path = write_scene(walls, test.poses, Path(folder), Path(str(path)).stem)
    scene = load(scene_path)
    with sim.World(scene, backend=backend) as world:
        build_cast = fit.cast(world, build, SCAN_HEIGHT)
        test_cast = fit.cast(world, test, SCAN_HEIGHT)
        at_registered = None
        if registered:
            test_reg, corr_t = register(test, walls)
            reg_cast = fit.cast(world, test_reg, SCAN_HEIGHT)
            at_registered = (reg_cast, _corrections(corr_t))
    quantum = range_quantum(scans.ranges)
    # the models: the build half only
    bctx = fit.beam_context(build.ranges, build_cast)
    try:
        noise = fit.fit_noise(build.ranges, build_cast, bctx, quantum)
    except ValueError as exc:  # too few plane beams: say whose, and what may cause it
        nan = int(np.isnan(build.ranges).sum())
        raise ValueError(f"{path}: {exc}" + (f" ({nan} readings of the build half are NaN, erroneous: each breaks "
                                              f"the 7-beam windows the noise is fitted on)" if nan else "")) from None
    dropout = fit.fit_dropout(build.ranges, build_cast, bctx["edge_map"])
    mixed = fit.fit_mixed(build.ranges, build_cast)
    rate = mixed["rate"]
    # the gap: the test half
    tctx = fit.beam_context(test.ranges, test_cast)
    p_drop = dropout.probability(test_cast, tctx["edge_map"])
    test_sim = fit.simulate(test_cast, noise, p_drop, test.range_max, seed, mixed_rate=rate)
    build_p = dropout.probability(build_cast, bctx["edge_map"])
    dyn = gap.dynamic_beams(test.ranges, test_cast.ranges)
    real_drop = np.isposinf(test.ranges)
    # an erroneous reading (NaN) is neither a return nor a no-return: left out of their comparison
    known, build_known = ~np.isnan(test.ranges), ~np.isnan(build.ranges)
    ret = gap.return_gap(test.ranges, test_sim, known)
    rendered = gap.rendered_pairs(test, build)
    report = {
        "log": {"path": str(path), "scans": len(scans), "beams": scans.n_beams, "build_scans": len(build),
                "test_scans": len(test), "split": "even scans build the twin, odd scans are held out",
                "range_quantum_m": quantum, "detector_sigma": scans.variance.to_dict()
                if hasattr(scans.variance, "to_dict") else str(scans.variance),
                "skipped": scans.meta.get("skipped", 0), "skipped_lines": scans.meta.get("skipped_lines", [])},
        "map": walls.summary(), "sensor": preset_summary(scans),
        **{k: ret[k] for k in ("hit_agreement", "balanced_hit_accuracy")},
        "returns": ret,
        "never_drop_baseline": gap.return_gap(test.ranges, np.where(np.isfinite(test_cast.ranges), 1.0, np.inf),
                                              known),
        # erroneous (NaN) readings are neither drops nor returns here either
        "dropout_auc": gap.auc(p_drop[known], real_drop[known]),
        "dropout_auc_build_half": gap.auc(build_p[build_known], np.isposinf(build.ranges)[build_known]),
        "gaps_per_scan_sim": gap.gaps_per_scan(test_sim),
        "gaps_per_scan_real": gap.gaps_per_scan(test.ranges),
        **_range_headline(gap.range_gap(test.ranges, test_sim, test_cast.ranges, test_cast.incidence,
                                        tctx["edge_real"], dyn)),
        "dynamic_beams": gap.dynamic_report(test.ranges, test_sim, dyn, _seen_through(walls, test)),
        "floor": {**gap.floor_gap(gap.floor_pairs(test.poses, build.poses), test.ranges, build.ranges, test_sim),
                  "rendered": gap.rendered_floor(test, build, test_sim, rendered, dyn)},
        "sigma_fit": noise.to_dict(),
        "plane_residuals": gap.plane_ks(test.ranges, test_sim, test_cast.ranges, tctx["plane"]),
        "dropout_model": dropout.to_dict(),
    }
    test_mixed = fit.fit_mixed(test.ranges, test_cast)
    report["mixed_returns"] = {**mixed, "rate_test_real": test_mixed["rate"],
                               "rate_test_sim": fit.fit_mixed(test_sim, test_cast)["rate"]}
    report["map"]["registration"] = registration
    if at_registered is not None:
        reg_cast, corr_t = at_registered
        reg_sim = fit.simulate(reg_cast, noise, dropout.probability(reg_cast, fit.jump_distance(reg_cast.ranges)),
                               test.range_max, seed, mixed_rate=rate)
        both = np.isfinite(test.ranges) & np.isfinite(reg_sim)
        d = np.abs(np.where(both, reg_sim - np.where(both, test.ranges, 0.0), np.nan))[both]
        report["range_gap"]["at_registered_poses"] = {
            "note": "diagnostic, not a headline: the held-out scans registered to the map with their own returns; "
                    "the difference from the headline is what their poses' error costs",
            "range_residual_median_m": float(np.median(d)), "range_residual_p90_m": float(np.percentile(d, 90)),
            "corrections": corr_t}
    return Twin(build, test, walls, scene_path, ladar_preset(scans), noise, dropout, test_cast, test_sim, p_drop,
                report, mixed, None if at_registered is None else reg_sim, rendered, dyn)


def _seen_through(walls, scans) -> np.ndarray:
    """(N, n) bool: each return of ``scans`` from a place the map's beams mostly passed
    through (:meth:`~gradedge.experiments.twin.map.WallMap.seen_through`); False where no return."""
    out = np.zeros(scans.ranges.shape, dtype=bool)
    ok = np.isfinite(scans.ranges) & (scans.ranges > 0)
    out[ok] = walls.seen_through(scans.points()[ok])
    return out


def _corrections(corr: np.ndarray) -> dict:
    """Median and 90th percentile of (N, 3) pose corrections |dx|, |dy| (m), |dθ| (deg)."""
    a = np.abs(corr)
    return {"scans": int(len(corr)), "median_dx_m": float(np.median(a[:, 0])), "median_dy_m": float(np.median(a[:, 1])),
            "median_dheading_deg": float(np.degrees(np.median(a[:, 2]))),
            "p90_shift_m": float(np.percentile(np.hypot(a[:, 0], a[:, 1]), 90)),
            "p90_dheading_deg": float(np.degrees(np.percentile(a[:, 2], 90)))}


def _range_headline(g: dict) -> dict:
    """The range gap with its two headline numbers first."""
    return {"range_residual_median_m": g.pop("range_residual_median_m"),
            "range_residual_p90_m": g.pop("range_residual_p90_m"), "range_gap": g}


def preset_summary(scans) -> dict:
    p = ladar_preset(scans)
    return {"beams": scans.n_beams, "fov_deg": float(np.degrees(p["fov"])), "angle_min_deg": float(np.degrees(p["angle_min"])),
            "angle_increment_deg": float(np.degrees(p["angle_increment"])), "range_min_m": p["range_min"],
            "range_max_m": p["range_max"], "logged_field_of_view": scans.meta.get("field_of_view")}
