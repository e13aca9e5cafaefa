"""A real scan and its twin overlaid, with two detectors' features, and the residual along the scan.

``plot_twin_scan(view)`` draws a :class:`TwinScanView` (computed by
:func:`gradedge.experiments.twin.figure.twin_scan_view`: compute first, draw after):

* top, in the sensor frame (m): the real returns (grey) and the twin's (orange), each
  detector's features on the real scan (filled markers) and on the twin (hollow);
* bottom: r_sim − r_real (m) along the beams, the beams where only one returns marked
  at the axis, the jumps of the real scan as thin vertical lines.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_twin_scan"]

_MARKERS = ("o", "s", "^", "D")
_COLORS = ("tab:red", "tab:blue", "tab:green", "tab:purple")


def plot_twin_scan(view, title: str | None = None):
    """The figure of ``view`` (module docstring); returns the matplotlib Figure."""
    from gradedge.experiments.viz.plots import new_figure, outside_legend

    fig, (ax, bx) = new_figure(2, 1, figsize=(8.0, 8.5), gridspec_kw={"height_ratios": [3, 1]},
                               layout="constrained")
    b = view.bearings
    for r, color, label in ((view.real, "0.45", "real returns"), (view.sim, "tab:orange", "twin returns")):
        ok = np.isfinite(r)
        ax.plot(r[ok] * np.cos(b[ok]), r[ok] * np.sin(b[ok]), ".", ms=2.0, color=color, label=label, zorder=1)
    for k, (name, (fr, fs)) in enumerate(view.features.items()):
        m, c = _MARKERS[k % 4], _COLORS[k % 4]
        for idx, r, face, which in ((fr, view.real, c, "real"), (fs, view.sim, "none", "twin")):
            ax.plot(r[idx] * np.cos(b[idx]), r[idx] * np.sin(b[idx]), m, ms=6, mfc=face, mec=c, mew=1.0,
                    linestyle="none", label=f"{name} on {which} ({idx.size})", zorder=3)
    ax.plot([0], [0], "k^", ms=8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x, sensor frame (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"scan {view.index}: the real scan and its twin")
    outside_legend(ax)
    i = np.arange(b.size)
    both = np.isfinite(view.real) & np.isfinite(view.sim)
    d = np.where(both, view.sim - np.where(both, view.real, 0.0), np.nan)
    bx.plot(i, d, "-", lw=0.8, color="k")
    for j in view.jumps:
        bx.axvline(j + 0.5, color="0.8", lw=0.5, zorder=0)
    only_real = np.isfinite(view.real) & ~np.isfinite(view.sim)
    only_sim = ~np.isfinite(view.real) & np.isfinite(view.sim)
    lo = -0.3
    bx.plot(i[only_real], np.full(only_real.sum(), lo), "|", color="tab:red", label="only the real scan returns")
    bx.plot(i[only_sim], np.full(only_sim.sum(), -lo), "|", color="tab:orange", label="only the twin returns")
    bx.set_ylim(-0.35, 0.35)
    bx.set_xlabel("beam")
    bx.set_ylabel("r_sim - r_real (m)")
    outside_legend(bx)
    return fig
