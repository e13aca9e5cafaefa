"""Figures in the style of the paper.  Each function draws on a given ``ax``.

* :func:`plan_view` — Fig. 11: one scan in Cartesian coordinates with its 3σ bounds
  and the features (circles), the vehicle as a triangle.
* :func:`repeat_view` — Fig. 12: every pose's features; stars for groups found from
  every pose, circles for groups found from at least two.
* :func:`range_bearing` — Figs. 7–10: range against bearing with the applied gate
  (dashed) and the features (stars).

The repeatability run's own four figures are four functions, :func:`draw_plan_view`,
:func:`draw_repeat_view`, :func:`draw_range_bearing` and :func:`draw_truth_curve`, each
taking only what it draws (:class:`PoseFigureData`, :class:`RepeatFigureData`, the truth
dict): light, picklable data from modules that do not import the simulator, so that a
worker process can draw them (:mod:`gradedge.experiments.viz.figure_jobs`) with the same bytes as
:func:`save_repeatability_figures` drawing them in the calling process.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["plan_view", "repeat_view", "range_bearing", "truth_curve_view", "save_repeatability_figures", "outside_legend",
           "new_figure", "PoseFigureData", "RepeatFigureData", "draw_plan_view", "draw_repeat_view",
           "draw_range_bearing", "draw_truth_curve", "REPEATABILITY_FIGURES", "repeatability_figure_jobs"]

#: The stems of the repeatability run's figures, in the order
#: :func:`save_repeatability_figures` returns their paths.
REPEATABILITY_FIGURES = ("fig11_plan_view", "fig12_repeatability", "fig7_range_bearing", "truth_curve")


@dataclass(frozen=True, eq=False)
class PoseFigureData:
    """What Figs. 11 and 7 draw of one pose (a :class:`~gradedge.experiments.pipeline.scene_run.PoseRun`
    without its truth and scoring, which come from the simulator's modules).

    pose : (x m, y m, heading rad).
    scan : gradedge.Scan.
    detection : gradedge.DetectionResult, its ``lower``/``upper`` (n,) float bounds (m).
    features : gradedge.experiments.scoring.features.Features, ``xy`` (m, 2) in m and ``event_index`` (m,) int.
    """

    pose: tuple
    scan: object
    detection: object
    features: object

    @classmethod
    def of(cls, run) -> "PoseFigureData":
        return cls(tuple(run.pose), run.scan, run.detection, run.features)


@dataclass(frozen=True, eq=False)
class RepeatFigureData:
    """What Fig. 12 draws: every pose's scan and features, the groups at one radius and
    the scene's view-independent edges.

    scene_name : str.
    radius : float, the association radius (m).
    sizes : (g,) int, poses per group; centres : (g, 2) float, group centres (m).
    runs : list of :class:`PoseFigureData`, one per pose.
    truth_points : (P, 2) float, the scene's view-independent edges (m).
    visible : (P, t) bool or None, which of them each of the t poses sees (None: all shown).
    """

    scene_name: str
    radius: float
    sizes: np.ndarray
    centres: np.ndarray
    runs: list
    truth_points: np.ndarray
    visible: np.ndarray | None

    @classmethod
    def of(cls, result, radius=None) -> "RepeatFigureData":
        """From a :class:`~gradedge.experiments.pipeline.scene_run.RepeatabilityResult` (or anything with
        its ``association(radius)``, ``runs``, ``scene`` and ``visible``)."""
        assoc = result.association(radius)
        return cls(result.scene.name, assoc.radius, np.asarray(assoc.sizes), np.asarray(assoc.centres),
                   [PoseFigureData.of(r) for r in result.runs], np.asarray(result.scene.truth.points),
                   getattr(result, "visible", None))


#: Keywords of ``new_figure`` that belong to the figure, not to its subplots.
_FIGURE_KEYS = ("figsize", "dpi", "layout", "constrained_layout", "tight_layout")


def new_figure(nrows=1, ncols=1, **kwargs):
    """``(figure, axes)`` like ``pyplot.subplots``, without pyplot: a
    :class:`matplotlib.figure.Figure` on its own Agg canvas, so no GUI backend is
    touched and the import costs about half of pyplot's.  Nothing needs closing: the
    figure goes with its last reference."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(**{k: kwargs.pop(k) for k in _FIGURE_KEYS if k in kwargs})
    FigureCanvasAgg(fig)
    return fig, fig.subplots(nrows, ncols, **kwargs)


def outside_legend(ax, fontsize=7):
    """The axes' legend right of them, never over the data (a saved figure is cropped
    to its content, legend included); every run figure's legend goes there."""
    return ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=fontsize)


def draw_vehicle(ax, pose, color="k", size=0.8):
    """The vehicle at ``pose`` (x m, y m, heading rad) on ``ax``: a filled triangle
    pointing along the heading, 1.8 ``size`` m long."""
    x, y, h = pose
    tri = np.array([[1.2, 0.0], [-0.6, 0.5], [-0.6, -0.5]]) * size
    rot = np.array([[np.cos(h), -np.sin(h)], [np.sin(h), np.cos(h)]])
    ax.fill(*(tri @ rot.T + [x, y]).T, color=color, zorder=5)


def _envelope_points(scan, ranges, limit):
    r = np.where(np.isfinite(ranges) & (ranges > 0) & (ranges < limit), ranges, np.nan)
    return scan.points(r)


def _gate_label(gate) -> str:
    return "gate bounds" if gate is None else f"{math.sqrt(gate):.3g}σ bounds (gate {gate:g})"


def plan_view(ax, run, limit=None, gate=None, limits=False):
    """Fig. 11 for one :class:`~gradedge.experiments.pipeline.scene_run.PoseRun`; ``gate`` (the
    detector's D threshold) names the bounds in the legend.  With ``limits`` the axes
    hold the range data and the vehicle with a 3 m margin, so that a bound far off
    (a singular one, footnote 4) does not shrink the scene.  The figure's right margin
    makes room for the legend right of the axes, so that a figure of the text's width stays
    that wide (it was 6.59 in for a 6.5-inch figure)."""
    ax.figure.subplots_adjust(right=0.8)
    scan, det = run.scan, run.detection
    limit = limit or scan.range_max
    pts = scan.points(np.where(scan.valid, scan.ranges, np.nan))
    ax.plot(*pts.T, ".", ms=1.5, color="0.2", label="range data")
    for arr, lab in ((det.lower, _gate_label(gate)), (det.upper, None)):
        e = _envelope_points(scan, arr, limit)
        ax.plot(*e.T, "--", lw=0.5, color="tab:blue", label=lab)
    f = run.features
    ax.plot(*f.xy.T, "o", ls="none", mfc="none", mec="tab:red", ms=6, label="features", gid="markers:features")
    draw_vehicle(ax, scan.pose)
    if limits:
        ok = np.all(np.isfinite(pts), axis=1)
        box = np.vstack([pts[ok], np.asarray(scan.pose[:2], float)[None, :]])
        lo, hi = box.min(axis=0) - 3.0, box.max(axis=0) + 3.0
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    outside_legend(ax)


def repeat_view(ax, result, radius=None, title=True):
    """Fig. 12: all poses' features, stars (all poses) and circles (at least two);
    ``title``: name the scene and radius above the axes.  ``result`` is a
    :class:`~gradedge.experiments.pipeline.scene_run.RepeatabilityResult` or a :class:`RepeatFigureData`."""
    data = result if isinstance(result, RepeatFigureData) else RepeatFigureData.of(result, radius)
    n = len(data.runs)
    for p, run in enumerate(data.runs):
        ax.plot(*run.features.xy.T, ".", ms=2, color="0.6")
        ax.plot(*run.scan.points(np.where(run.scan.valid, run.scan.ranges, np.nan)).T, ",", color="0.85")
        draw_vehicle(ax, run.scan.pose, color="tab:green")
    if len(data.sizes):
        all_ = data.sizes == n
        two = (data.sizes >= 2) & ~all_
        # Circles are the groups of 2 … n−1 poses only; "≥ 2 poses" in the tables
        # counts the stars too, so the legend says both.
        ax.plot(*data.centres[two].T, "o", ls="none", mfc="none", mec="tab:blue", ms=7,
                label=f"found from 2–{n - 1} poses ({int(two.sum())}; ≥ 2 in all: {data.sizes.size})",
                gid="markers:two")
        ax.plot(*data.centres[all_].T, "*", ls="none", color="tab:red", ms=11,
                label=f"found from all {n} poses ({int(all_.sum())})", gid="markers:all")
    truth = data.truth_points
    visible = data.visible
    if len(truth):
        seen = visible.any(axis=1) if visible is not None else np.ones(len(truth), bool)
        ax.plot(*truth[seen].T, "x", ls="none", color="k", ms=5, gid="markers:truth",
                label=f"true view-independent edges seen from a pose ({int(seen.sum())} of {len(truth)})")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(f"{data.scene_name}: radius {data.radius:g} m")
    outside_legend(ax)


def range_bearing(ax, scan, detection, features_index=None, window=None, limit=None, gate=None):
    """Figs. 7–10: range vs bearing, the applied gate (dashed) and the features."""
    b = scan.bearings
    sel = np.ones(b.size, bool) if window is None else (b >= window[0]) & (b <= window[1])
    limit = limit or min(scan.range_max, np.nanmax(np.where(scan.valid, scan.ranges, np.nan)) * 1.5)
    r = np.where(scan.valid, scan.ranges, np.nan)
    ax.plot(b[sel], r[sel], "-", lw=0.8, color="k", label="range")
    k = "√gate" if gate is None else f"{math.sqrt(gate):.3g}"
    for arr, lab in ((detection.lower, f"gate (lower − {k}√s, upper + {k}√s)"), (detection.upper, None)):
        v = np.where(np.isfinite(arr) & (arr > 0) & (arr < limit), arr, np.nan)
        ax.plot(b[sel], v[sel], "--", lw=0.6, color="tab:blue", label=lab)
    idx = detection.indices if features_index is None else np.asarray(features_index)
    idx = idx[sel[idx]] if idx.size else idx
    ax.plot(b[idx], scan.ranges[idx], "*", ls="none", color="tab:red", ms=8, label="features", gid="markers:features")
    ax.set_xlabel("bearing (rad)")
    ax.set_ylabel("range (m)")
    ax.set_ylim(0, limit)
    outside_legend(ax)


def truth_curve_view(axes, truth: dict):
    """Precision (left) and recall (right) against the crease angle of the truth, one
    line per match tolerance, from ``metrics["truth"]["curve"]``; the headline crease
    angle as a dotted line."""
    curve = truth["curve"]
    tols = sorted({c["tolerance_m"] for c in curve})
    for ax, key in zip(axes, ("precision", "recall")):
        for tol in tols:
            pts = [(c["crease_deg"], c[key]) for c in curve if c["tolerance_m"] == tol and c[key] is not None]
            if pts:
                ax.plot(*np.array(pts).T, "o-", ms=3, lw=1, label=f"within {tol:g} m")
        ax.axvline(truth["crease_deg"], ls=":", color="0.3", lw=1)
        ax.set_xlabel("crease angle of the truth (deg)")
        ax.set_ylabel(key)
        ax.set_ylim(0, 1.02)
        ax.grid(alpha=0.3)
    # the legend right of the right panel, the note of the dotted line in it: neither
    # over a curve nor against the figure's title
    leg = outside_legend(axes[1])
    leg.set_title(f"dotted: the headline\ncrease angle, {truth['crease_deg']:g}°", prop={"size": 7})


def draw_plan_view(stem, options, run, scene_name: str, gate) -> Path:
    """Fig. 11 style of one pose (``run``: :class:`PoseFigureData` or a PoseRun), written
    as ``stem`` + suffix with ``options``; returns the path."""
    from gradedge.experiments.viz.figure_output import TEXT_WIDTH_IN as w, paper_style, save_figure

    with paper_style():
        fig, ax = new_figure(figsize=(w, 0.72 * w))
        plan_view(ax, run, gate=gate, limits=True)
        ax.set_title(f"Fig. 11 style: {scene_name}, pose {tuple(round(v, 2) for v in run.pose)}")
        return save_figure(fig, stem, options)


def draw_repeat_view(stem, options, data: RepeatFigureData) -> Path:
    """Fig. 12 style, written as ``stem`` + suffix; returns the path."""
    from gradedge.experiments.viz.figure_output import TEXT_WIDTH_IN as w, paper_style, save_figure

    with paper_style():
        fig, ax = new_figure(figsize=(w, 0.72 * w))
        repeat_view(ax, data)
        return save_figure(fig, stem, options)


def draw_range_bearing(stem, options, run, gate) -> Path:
    """Figs. 7–8 style of pose 0 (``run``: :class:`PoseFigureData` or a PoseRun), written
    as ``stem`` + suffix; returns the path."""
    from gradedge.experiments.viz.figure_output import TEXT_WIDTH_IN as w, paper_style, save_figure

    with paper_style():
        fig, ax = new_figure(figsize=(w, 0.4 * w))
        range_bearing(ax, run.scan, run.detection, run.features.event_index, gate=gate)
        ax.set_title("Figs. 7–8 style: range vs bearing, pose 0")
        return save_figure(fig, stem, options)


def draw_truth_curve(stem, options, truth: dict, scene_name: str) -> Path:
    """Precision and recall against the truth's crease angle (``truth``: the metrics'
    ``truth`` dict, with its ``curve``), written as ``stem`` + suffix; returns the path."""
    from gradedge.experiments.viz.figure_output import TEXT_WIDTH_IN as w, paper_style, save_figure

    with paper_style():
        fig, axes = new_figure(1, 2, figsize=(w, 0.4 * w))
        truth_curve_view(axes, truth)
        fig.suptitle(f"{scene_name}: precision and recall against the truth's crease angle")
        return save_figure(fig, stem, options)


def repeatability_figure_jobs(result, run_dir: Path, options=None, parts=REPEATABILITY_FIGURES) -> list[tuple]:
    """The figures of ``parts`` (stems of :data:`REPEATABILITY_FIGURES`) as ``(stem,
    function, args)`` jobs, in the order of ``parts``; ``function(*args)`` draws and
    writes the figure and returns its path.  ``result`` needs ``config`` and ``scene``
    and only what the figure draws: a pose-0 figure ``result.runs[0]``, the truth curve
    ``result.truth`` (no job when it has no ``curve``), Fig. 12 all of it."""
    run_dir = Path(run_dir)
    jobs = []
    gate = result.config.detector.gate
    for part in parts:
        stem = run_dir / part
        if part == "fig11_plan_view":
            jobs.append((part, draw_plan_view, (stem, options, PoseFigureData.of(result.runs[0]), result.scene.name,
                                                gate)))
        elif part == "fig12_repeatability":
            jobs.append((part, draw_repeat_view, (stem, options, RepeatFigureData.of(result))))
        elif part == "fig7_range_bearing":
            jobs.append((part, draw_range_bearing, (stem, options, PoseFigureData.of(result.runs[0]), gate)))
        elif part == "truth_curve":
            if "curve" in result.truth:
                jobs.append((part, draw_truth_curve, (stem, options, result.truth, result.scene.name)))
        else:
            raise ValueError(f"repeatability figure {part!r}: expected one of {', '.join(REPEATABILITY_FIGURES)}")
    return jobs


def save_repeatability_figures(result, run_dir: Path, options=None) -> list[Path]:
    """The repeatability run's own figures (Fig. 11 and 12 style, range against bearing,
    the truth curve) in ``run_dir``, written with ``options``
    (:class:`gradedge.experiments.viz.figure_output.FigureOptions`: format and dpi), one after the
    other in this process; :class:`gradedge.experiments.viz.figure_jobs.RepeatabilityFigures` draws
    the same jobs in worker processes."""
    return [fn(*args) for _stem, fn, args in repeatability_figure_jobs(result, run_dir, options)]
