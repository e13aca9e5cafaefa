"""The console tables of a run, one per source kind: what ``gradedge repeatability`` prints.

:func:`summary` picks the table of a result's kind; each reads only ``metrics.json``'s
dict, so a saved run prints the same table (``gradedge report``).
"""

from __future__ import annotations

import numpy as np

from gradedge.experiments.scoring.metrics import summary_table

__all__ = ["fmt", "summary", "protocol_summary", "scene_summary", "three_d_summary", "log_summary"]


def fmt(v, digits=2):
    """``—`` for None, a float at ``digits`` decimals, anything else as text."""
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def summary(metrics: dict, kind: str) -> str:
    """The table of a run of ``kind`` (``scene``, ``scene3d`` or ``log``): the protocol's
    headline and κ grid first when it was scored (:func:`protocol_summary`), then the
    source's own table."""
    body = log_summary(metrics) if kind == "log" else \
        three_d_summary(metrics) if kind == "scene3d" else scene_summary(metrics)
    head = protocol_summary(metrics)
    return f"{head}\n\n{body}" if head else body


def _interval(ci, digits=2) -> str:
    return "[—]" if not ci else f"[{ci[0]:.{digits}f}, {ci[1]:.{digits}f}]"


def protocol_summary(metrics: dict) -> str:
    """The per-feature protocol's lines (empty when the run did not score it): the
    headline — rate, chance with its band, κ with its 95 % interval, p — then κ over the
    table's ε × features-a-scan grid, then the paper's count as a reproduction line.
    A detector with no own features is said to have none, not given a score."""
    rep = metrics.get("repeatability")
    if not rep:
        return ""
    h = rep["headline"]
    lines = [f"repeatability per feature ({rep['windows']} windows; one-to-one within eps over what both poses "
             f"see, the N strongest a scan; kappa = (rate - chance) / (1 - chance)):"]
    if h is None:
        lines.append("  (the headline cell, eps 0.2 m and 20 a scan, is not in this run's table)")
    elif h["kappa"] is None:
        lines.append(f"  eps {h['eps_m']:g} m, {h['count']} a scan: no features (kappa undefined: nothing to match)")
    else:
        lines.append(f"  eps {h['eps_m']:g} m, {h['count']} a scan: rate {h['rate']:.2f}, chance {h['chance']:.2f} "
                     f"{_interval(h['chance_ci95'])}, kappa {h['kappa']:.3f} {_interval(h['kappa_ci95'], 3)}, "
                     f"p {h['p_value']:.3g} ({h['pairs']} pairs; interval over {h['interval_unit']})")
    table = rep.get("table") or []
    eps = sorted({r["eps_m"] for r in table})
    counts = []
    for r in table:
        if r["count"] not in counts:
            counts.append(r["count"])
    if len(table) > 1:
        cell = {(r["eps_m"], r["count"]): r for r in table}
        lines.append("  kappa by eps (rows) and features a scan (columns):")
        lines.append("  " + f"{'eps':>8}" + "".join(f"{('all' if c is None else c):>8}" for c in counts))
        for e in eps:
            vals = [cell.get((e, c), {}).get("kappa") for c in counts]
            lines.append("  " + f"{e:>7g}m" + "".join(f"{'—' if v is None else f'{v:.3f}':>8}" for v in vals))
    own = (metrics.get("truth") or {}).get("own")
    if own:
        cls = ", ".join(f"{k} {fmt(v['recall'])} ({v['n_truth']})" for k, v in own["by_truth_class"].items())
        loc, delay = own.get("localisation_m"), own.get("delay_samples")
        free = own["free_edge"]
        lines.append(f"own features against the truth at {own['crease_deg']:g} deg, within {own['tolerance_m']:g} m "
                     f"(free edges apart): precision {fmt(own['precision'])}, recall {fmt(own['recall'])}; "
                     f"recall by class: {cls}")
        lines.append(f"  matched: localisation {fmt(loc and loc['mean'], 3)} m mean, on-line delay "
                     f"{fmt(delay and delay['mean'], 1)} samples mean (max {fmt(delay and delay['max'], 0)}); "
                     f"free edges: precision {fmt(free['precision'])}, recall {fmt(free['recall'])}")
    pc = metrics.get("paper_count")
    if pc:
        lines.append(f"reproduction of Section 5 (not a score): {pc['found_from_all_poses']} features of window 0 "
                     f"found from all {pc['poses']} poses within {pc['radius_m']:g} m, free edges included"
                     + (" (the paper: 18)" if metrics.get("scene") == "paper_outdoor" else ""))
    return "\n".join(lines)


def scene_summary(metrics: dict) -> str:
    """The 2-D scene run's table: features per pose, the counts per radius, the truth."""
    lines = [
        f"scene {metrics['scene']}, detector {metrics['detector']} {metrics['detector_config']}, "
        f"features on the {metrics['features_config']['side']} side, gaps {'counted' if metrics['features_config']['gaps'] else 'ignored'}",
        f"features per pose: {metrics['features_per_pose']} "
        f"(free edges {metrics['free_features_per_pose']}, detected {metrics['gradient_features_per_pose']})",
        "",
        summary_table(metrics),
        "",
    ]
    t = metrics["truth"]
    lines.append(f"truth (within {t['tolerance_m']} m): precision {fmt(t['precision'])}, recall {fmt(t['recall'])}, "
                 f"f1 {fmt(t['f1'])}")
    for key, sub in t["by_label"].items():
        lines.append(f"  {key:17s} precision {fmt(sub['precision'])} recall {fmt(sub['recall'])}")
    g = metrics["repeated_groups_at_true_discontinuities"]["all_poses"]
    lines.append(f"all-pose groups at a true view-independent edge: {g['real']} of {g['groups']}")
    if metrics["scene"] == "paper_outdoor" and "paper_count" not in metrics:  # the paper's scene; else said above
        lines.append("(the paper reports 18 features found from all five positions within 1 m)")
    return "\n".join(lines)


def three_d_summary(metrics: dict) -> str:
    """The run's table: gain and chance per radius, then truth by class, kind and ring.

    Counts are whole numbers, so their chance intervals (percentiles interpolated
    between draws) are printed rounded to whole numbers; columns line up; classes
    without truth (the features that matched none) are left out of the class lines;
    the per-ring line is wrapped at about 100 characters, between rings."""
    import textwrap

    from gradedge.experiments.scoring.metrics import format_ratio

    head = (f"{'radius':>7} | {'all poses: gain':>15} {'chance gain [95 %]':>20} {'ratio':>7} | {'count':>6} "
            f"{'null':>5}")
    lines = [f"{metrics['sensor']['name']} ({metrics['sensor']['rings']} rings) on {metrics['config']['scene']}, "
             f"{metrics['n_poses']} poses, detector {metrics['config']['detector']}: "
             f"{np.mean(metrics['features_per_pose']):.0f} features a sweep", head]
    for row in metrics["by_radius"]:
        lo, hi = row["chance_gain_all_ci95"]
        band = f"{row['chance_gain_all']:.2f} [{round(lo):d}, {round(hi):d}]"
        lines.append(f"{row['radius_m']:>6g}m | {row['gain_all']:>15} {band:>20} {format_ratio(row, 'ratio_gain_all'):>7} | "
                     f"{row['repeated_all']:>6} {row['null_repeated_all']:>5}")
    tr = metrics["truth"]

    def f(v):
        return "n/a" if v is None else f"{v:.2f}"

    lines.append(f"truth (ring crossings of creases, feet and silhouettes, within {tr['tolerance_m']} m): "
                 f"precision {f(tr['precision'])}, recall {f(tr['recall'])} ({tr['matched']} of {tr['n_truth']})")
    apart = tr.get("rings_without_truth") or {}
    if apart.get("rings"):
        lines.append(f"  rings that cross no true edge, their {apart['n_features']} features reported apart: "
                     + ", ".join(f"{e:+.1f}" for e in apart["elevations_deg"]) + " deg")
    for split in ("by_class", "by_kind"):
        parts = [f"{k} {f(v['precision'])}/{f(v['recall'])} ({v['n_truth']})" for k, v in tr[split].items()
                 if v.get("n_truth")]
        lines.append("  " + ", ".join(parts))
    rings = [f"{r['elevation_deg']:+.1f}: {f(r['precision'])}/{f(r['recall'])}" for r in tr["by_ring"]]
    lines.extend(textwrap.wrap(", ".join(s.replace(" ", "\u00a0") for s in rings), width=100,
                               initial_indent="  by ring (elevation: precision/recall): ", subsequent_indent="    ",
                               break_on_hyphens=False))
    lines = [line.replace("\u00a0", " ") for line in lines]
    return "\n".join(lines)


def log_summary(metrics: dict) -> str:
    """The terminal table: header lines, then :func:`gradedge.experiments.scoring.metrics.summary_table`."""
    rd = metrics["read"]
    sp = metrics["features_per_scan"]
    noise = metrics["noise"]
    lines = [
        f"{metrics['source']} ({rd['format']}): {rd['scans']} scans read, {rd['no_return']} no-returns -> +inf, "
        f"{rd['skipped']} bad lines skipped" + (" (lenient)" if rd["skipped"] else "")
        + (f", poses from {rd['pose_topic']}" if rd.get("pose_topic") else "")
        + (f", {rd['dropped']} scans dropped (stamped outside the poses' time range)" if rd.get("dropped") else "")
        + (", file truncated: only the scans before the break are kept (lenient)" if rd.get("truncated") else ""),
        f"range noise: {noise['model']['description']} ({noise['source']})",
        f"detector {metrics['detector']} {metrics['detector_config']}, features on the "
        f"{metrics['features_config']['side']} side, gaps {'counted' if metrics['features_config']['gaps'] else 'ignored'}",
        f"{metrics['n_windows']} {metrics['windows_config']['rule']}"
        + (" (stopped early)" if metrics["stopped_early"] else ""),
        f"features per scan: mean {fmt(sp['mean'], 1)}, std {fmt(sp['std'], 1)}, min {fmt(sp['min'], 0)}, "
        f"max {fmt(sp['max'], 0)}; free edges per pose {[round(v, 1) for v in metrics['free_features_per_pose']]}",
        "",
        summary_table(metrics, unit="scans"),
    ]
    return "\n".join(lines)
