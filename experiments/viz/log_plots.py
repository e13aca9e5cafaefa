"""The figure of a log run: the trajectory with its windows, and the best window's groups."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gradedge.experiments.scoring.window import WindowScore
from gradedge.experiments.viz.plots import outside_legend

__all__ = ["plot_trajectory", "plot_window_groups", "save_log_figures"]


def plot_trajectory(ax, result):
    """The robot's path, each window's scans, and the best window (see :meth:`best_window`)."""
    ax.plot(result.trajectory[:, 0], result.trajectory[:, 1], "-", color="0.75", lw=0.8, label="path")
    best = result.best_window()
    for w in result.windows:
        xy = np.array([s.pose[:2] for s in w.scans])
        ax.plot(*xy.T, ".-", ms=3, lw=1.2, color="tab:red" if w is best else "tab:blue", alpha=1 if w is best else 0.5)
    ax.plot([], [], ".-", color="tab:blue", label=f"{len(result.windows)} windows")
    ax.plot([], [], ".-", color="tab:red", label=f"window {best.index} (below)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    w = result.config.windows
    ax.set_title(f"the path: windows of {w.window} scans ≥ {w.spacing:g} m apart", fontsize=8)
    outside_legend(ax)


def plot_window_groups(ax, window: WindowScore, radius: float):
    """Fig. 12 style for one window: the scans' returns and features, stars for the groups
    found from every scan (the paper's count)."""
    from gradedge.experiments.viz.plots import draw_vehicle

    assoc = window.association(radius)
    n = len(window.scans)
    for k, s in enumerate(window.scans):
        ax.plot(*s.candidates.T, ",", color="0.7", label="returns" if k == 0 else None)
        ax.plot(*s.features.xy.T, ".", ms=2.5, color="0.4", label="features" if k == 0 else None)
        draw_vehicle(ax, s.pose, color="tab:green", size=0.25)
    ax.plot([], [], "^", color="tab:green", label="the scans' poses")
    if len(assoc.sizes):
        all_ = assoc.sizes == n
        ax.plot(*assoc.centres[all_].T, "*", color="tab:red", ms=9, label=f"found from all {n} ({int(all_.sum())})")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ids = [sc.scan_id for sc in window.scans]
    ax.set_title(f"window {window.index} (scans {ids[0]}–{ids[-1]}), within {radius:g} m", fontsize=8)
    outside_legend(ax)


def save_log_figures(result, run_dir, options=None) -> list[Path]:
    """``windows.png`` (or .pdf/.svg: ``options``, :class:`gradedge.experiments.viz.figure_output.FigureOptions`):
    the trajectory with its windows, and the best window's groups."""
    from gradedge.experiments.viz.figure_output import TEXT_WIDTH_IN, paper_style, save_figure
    from gradedge.experiments.viz.plots import new_figure

    with paper_style():
        # one above the other: a path is wide, and side by side each panel was a thin strip
        fig, (a, b) = new_figure(2, 1, figsize=(TEXT_WIDTH_IN, 1.0 * TEXT_WIDTH_IN),
                                 gridspec_kw={"height_ratios": [1.0, 1.0], "hspace": 0.35})
        plot_trajectory(a, result)
        plot_window_groups(b, result.best_window(), result.experiment.radius)
        return [save_figure(fig, Path(run_dir) / "windows", options)]
