"""What a real-data repeatability run writes: files, figures and the terminal summary."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

import gradedge as ge
from gradedge.experiments.config import dump_toml
from gradedge.experiments.pipeline.log_run import LogRepeatabilityResult
from gradedge.experiments.scoring.metrics import COUNT_KEYS, score_metrics, summary_table, write_features_csv
from gradedge.experiments.scoring.window import WindowScore

__all__ = ["write_log_repeatability", "window_rows", "plot_trajectory", "plot_window_groups", "save_log_figures",
           "summary"]


def window_rows(result: LogRepeatabilityResult) -> list[dict]:
    """Per window and radius: the counts (the rows of ``windows.csv``)."""
    out = []
    for w in result.windows:
        m = score_metrics([w], result.experiment.radius)
        for row in m["by_radius"]:
            out.append({"window": w.index, "radius_m": row["radius_m"],
                        "scans": " ".join(str(s.scan_id) for s in w.scans),
                        "travel_start_m": result.travel[w.scans[0].scan_id],
                        "travel_end_m": result.travel[w.scans[-1].scan_id],
                        "features": " ".join(str(len(s.features)) for s in w.scans),
                        **{k: row[k] for k in COUNT_KEYS}})
    return out


def write_log_repeatability(result: LogRepeatabilityResult, run_dir, figures: bool = True, figure_options=None) -> dict:
    """``config.toml``, ``metrics.json``, ``run.json``, ``features.csv``, ``windows.csv``
    and (``figures``) ``windows.png`` into ``run_dir``; returns the metrics."""
    from gradedge.experiments.results import write_json, write_run_json

    run_dir = Path(run_dir)
    (run_dir / "config.toml").write_text(dump_toml(result.config.to_dict()), encoding="utf-8")
    metrics = result.metrics()
    write_json(run_dir / "metrics.json", metrics)
    write_run_json(run_dir, result.timings)
    write_features_csv(run_dir / "features.csv", result.windows, result.experiment.radius)
    rows = window_rows(result)
    with open(run_dir / "windows.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for row in rows:
            w.writerow({k: ("" if v is None else f"{v:.4f}" if isinstance(v, float) else v) for k, v in row.items()})
    if figures:
        save_log_figures(result, run_dir, figure_options)
    return metrics


def plot_trajectory(ax, result: LogRepeatabilityResult):
    """The robot's path, each window's scans, and the best window (see :meth:`best_window`)."""
    ax.plot(result.trajectory[:, 0], result.trajectory[:, 1], "-", color="0.75", lw=0.8, label="path")
    best = result.best_window()
    for w in result.windows:
        xy = np.array([s.pose[:2] for s in w.scans])
        ax.plot(*xy.T, ".-", ms=3, lw=1.2, color="tab:red" if w is best else "tab:blue", alpha=1 if w is best else 0.5)
    ax.plot([], [], ".-", color="tab:blue", label=f"{len(result.windows)} windows")
    ax.plot([], [], ".-", color="tab:red", label=f"window {best.index} (right)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(result.config.windows.describe(), fontsize=8)
    ax.legend(loc="best", fontsize=7)


def plot_window_groups(ax, window: WindowScore, radius: float):
    """Fig. 12 style for one window: stars for groups from every scan, circles for ≥ 2."""
    from gradedge.experiments.viz.plots import _vehicle

    assoc = window.association(radius)
    n = len(window.scans)
    for s in window.scans:
        ax.plot(*s.candidates.T, ",", color="0.7")
        ax.plot(*s.features.xy.T, ".", ms=2.5, color="0.4")
        _vehicle(ax, s.pose, color="tab:green", size=0.25)
    if len(assoc.sizes):
        all_ = assoc.sizes == n
        two = (assoc.sizes >= 2) & ~all_
        ax.plot(*assoc.centres[two].T, "o", mfc="none", mec="tab:blue", ms=7,
                label=f"found from 2–{n - 1} scans ({int(two.sum())})")
        ax.plot(*assoc.centres[all_].T, "*", color="tab:red", ms=11, label=f"found from all {n} ({int(all_.sum())})")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"window {window.index}: scans {[sc.scan_id for sc in window.scans]}, radius {radius:g} m", fontsize=8)
    ax.legend(loc="upper right", fontsize=7)


def save_log_figures(result: LogRepeatabilityResult, run_dir, options=None) -> list[Path]:
    """``windows.png`` (or .pdf/.svg: ``options``, :class:`experiments.figure_output.FigureOptions`):
    the trajectory with its windows, and the best window's groups."""
    from gradedge.experiments.viz.figure_output import TEXT_WIDTH_IN, paper_style, save_figure
    from gradedge.experiments.viz.plots import new_figure

    with paper_style():
        fig, (a, b) = new_figure(1, 2, figsize=(TEXT_WIDTH_IN, 0.5 * TEXT_WIDTH_IN))
        plot_trajectory(a, result)
        plot_window_groups(b, result.best_window(), result.experiment.radius)
        return [save_figure(fig, Path(run_dir) / "windows", options)]


def _fmt(v, digits=2):
    return "—" if v is None else f"{v:.{digits}f}"


def summary(metrics: dict) -> str:
    """The terminal table: header lines, then :func:`experiments.scoring.summary_table`."""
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
        f"features per scan: mean {_fmt(sp['mean'], 1)}, std {_fmt(sp['std'], 1)}, min {_fmt(sp['min'], 0)}, "
        f"max {_fmt(sp['max'], 0)}; free edges per pose {[round(v, 1) for v in metrics['free_features_per_pose']]}",
        "",
        summary_table(metrics, unit="scans"),
    ]
    return "\n".join(lines)
