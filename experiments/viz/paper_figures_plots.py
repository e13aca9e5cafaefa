"""Drawing helpers for ``gradedge figures`` (the paper's Figs. 3–6).  Each draws on given axes.

* :func:`range_and_gradient` — Figs. 3–5: range (upper) and Δ dy_s/dx_s (lower)
  against scan angle, optionally with the noise-free line-of-sight curves beside the
  noisy ones.
* :func:`bounds_construction` — Fig. 6: the construction of d⁻ and d⁺ (Eqs. 2–3) from
  three samples A, B, E, drawn from :func:`gradedge.geometry.range_bounds` and checked
  against an independent line intersection.
* :func:`caption_below` — the caption as text under a figure.

Figs. 7–10 use :func:`gradedge.experiments.viz.plots.range_bearing`.  matplotlib is imported by
:func:`gradedge.experiments.viz.plots.new_figure` (Agg backend) before any of these run.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass

import numpy as np

__all__ = ["range_and_gradient", "gate_margins", "Construction", "construction", "bounds_construction",
           "letter_features",
           "caption_below", "clip_limit"]


def clip_limit(values, quantile=0.98, factor=1.5, floor=1e-6) -> float:
    """A symmetric y limit for a noisy trace: ``factor`` × the ``quantile`` of |values|.

    values : (n,) float, NaN/inf ignored.  Returns a float > 0 (``floor`` if empty).
    """
    v = np.abs(np.asarray(values, dtype=float))
    v = v[np.isfinite(v)]
    if v.size == 0:
        return floor
    return max(float(np.quantile(v, quantile)) * factor, floor)


def range_and_gradient(ax_range, ax_grad, bearings, ranges, delta, *, reference=None, marks=(),
                       label="range", ref_label="line of sight (noise-free)", ylim_delta=None):
    """Figs. 3–5: range and Δ dy_s/dx_s against scan angle.

    Parameters
    ----------
    ax_range, ax_grad : matplotlib Axes
        Upper (range) and lower (Δ) panels; they should share x.
    bearings : (n,) float
        Scan angle of each sample (rad).
    ranges : (n,) float
        Range (m), NaN where there is no valid sample.
    delta : (n,) float
        Δ dy_s/dx_s at each sample as the middle point B of a triple, NaN where the
        triple is incomplete.
    reference : tuple of two (n,) float or None
        ``(ranges, delta)`` of the noise-free line-of-sight scan, in orange (behind the range, over Δ).
    marks : sequence of (float, str)
        Scan angles to mark with a dotted vertical line, and their legend label.
    ylim_delta : float or None
        Symmetric limit of the Δ axis; None → :func:`clip_limit` of ``delta``.
        Values beyond it are counted in the legend.
    """
    b = np.asarray(bearings, dtype=float)
    if reference is not None:
        ax_range.plot(b, reference[0], "-", lw=1.6, color="tab:orange", alpha=0.8, label=ref_label)
        ax_grad.plot(b, reference[1], "-", lw=1.2, color="tab:orange", zorder=3, label=ref_label)  # on top
    ax_range.plot(b, ranges, "-", lw=0.8, color="k", label=label)
    lim = clip_limit(delta) if ylim_delta is None else float(ylim_delta)
    d = np.asarray(delta, dtype=float)
    beyond = int(np.sum(np.abs(d[np.isfinite(d) | np.isinf(d)]) > lim))
    top = np.nanmax(np.abs(np.where(np.isfinite(d), d, np.nan))) if np.isfinite(d).any() else float("nan")
    dlab = f"Δ dy_s/dx_s (max |Δ| = {top:.2g}" + (f", {beyond} values beyond the axis)" if beyond else ")")
    ax_grad.plot(b, np.clip(d, -lim, lim), "-", lw=0.7, color="k", label=dlab)
    ax_grad.axhline(0.0, color="0.6", lw=0.5, zorder=1)
    seen = set()
    for angle, lab in marks:
        for ax in (ax_range, ax_grad):
            ax.axvline(angle, ls=":", lw=0.9, color="tab:green", label=None if (lab in seen or ax is ax_grad) else lab)
        seen.add(lab)
    ax_grad.set_ylim(-lim, lim)
    ax_range.set_ylabel("range (m)")
    ax_grad.set_ylabel("Δ dy_s/dx_s")
    ax_grad.set_xlabel("scan angle (rad)")
    ax_range.legend(loc="upper center", fontsize=7)  # a wall or cliff seen face-on dips in the middle
    ax_grad.legend(loc="upper right", fontsize=7)
    for ax in (ax_range, ax_grad):
        ax.grid(alpha=0.25)


def gate_margins(ax, bearings, ranges, lower, upper, indices, selected, linthresh=0.01):
    """Under Figs. 7–10: the applied gate about the measured range, ``lower − z`` and ``upper − z``.

    A sample is inside the gate when ``lower − z ≤ 0 ≤ upper − z``; a feature is where
    a curve crosses zero.  Symmetric-log y axis (linear within ±``linthresh`` m).

    bearings, ranges, lower, upper : (n,) float (rad, m); indices : (m,) int features;
    selected : (n,) bool samples to draw.
    """
    b = np.where(selected, bearings, np.nan)
    with np.errstate(invalid="ignore"):
        lo = np.where(np.isfinite(lower) & np.isfinite(ranges), lower - ranges, np.nan)
        hi = np.where(np.isfinite(upper) & np.isfinite(ranges), upper - ranges, np.nan)
    # dotted, in their own colours: the range panel's dashed blue is the gate itself, and
    # one look for two lines would leave the shared legend ambiguous
    ax.plot(b, hi, ":", lw=0.9, color="tab:purple", label="upper + 3√s − range")
    ax.plot(b, lo, ":", lw=0.9, color="tab:cyan", label="lower − 3√s − range")
    # the zero line is the measured range itself: the range panel's black line already
    # names it in the shared legend (a second black entry, "range (0)", said it twice)
    ax.axhline(0.0, color="k", lw=0.8)
    idx = np.asarray([int(i) for i in indices if selected[int(i)]], dtype=int)
    ax.plot(bearings[idx], np.zeros(idx.size), "*", color="tab:red", ms=7, label="features")
    ax.set_yscale("symlog", linthresh=linthresh)
    ax.set_ylabel("gate − range (m)\n(0: the range)")
    ax.set_xlabel("scan angle (rad)")
    ax.grid(alpha=0.25)
    ax.legend(loc="upper right", fontsize=7, ncol=4)


@dataclass(frozen=True)
class Construction:
    """The points and lines of Fig. 6 for ranges d0, d1, d2 at bearings 0, γ, 2γ.

    All points are (2,) float in the sensor frame (m), the sensor at the origin.
    ``F`` and ``G`` are the two bounds on the next ray (bearing 3γ) found by
    intersecting lines, ``d_minus``/``d_plus`` the same from Eqs. 2–3
    (:func:`gradedge.geometry.range_bounds`), ``delta`` the Section 2 Δ
    (:func:`gradedge.geometry.gradient_change`) and ``slope_BE`` the gradient of BE
    measured in the drawn frame along AB.
    """

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    F: np.ndarray
    G: np.ndarray
    ray: np.ndarray
    gamma: float
    d_minus: float
    d_plus: float
    t_minus: float
    t_plus: float
    delta: float
    slope_BE: float


def _meet(p, w, ray):
    """t such that t·ray lies on the line p + s w (2-D cross products)."""
    cross = lambda u, v: u[0] * v[1] - u[1] * v[0]  # noqa: E731
    return cross(p, w) / cross(ray, w)


def construction(d0, d1, d2, gamma) -> Construction:
    """Fig. 6 by plain line intersection, beside Eqs. 2–3.

    u runs along AB (x_s); n, normal to it and pointing away from the sensor, is y_s
    (the sign convention of :func:`gradedge.geometry.gradient_change`, so
    ``slope_BE == delta``).  The next segment from E
    either keeps the gradient of AB (0 in this frame: change −Δ, gives d⁻) or takes
    gradient 2Δ (change +Δ, gives d⁺), where Δ is the gradient of BE in the frame.
    """
    from gradedge.geometry import gradient_change, range_bounds

    ray = lambda k: np.array([np.cos(k * gamma), np.sin(k * gamma)])  # noqa: E731
    A, B, E, r3 = d0 * ray(0), d1 * ray(1), d2 * ray(2), ray(3)
    a, b = B - A, E - B
    u = a / np.linalg.norm(a)
    n = np.array([u[1], -u[0]])  # away from the sensor for a counter-clockwise sweep
    bu, bn = float(b @ u), float(b @ n)
    t_minus = _meet(E, u, r3)
    t_plus = _meet(E, bu * u + 2.0 * bn * n, r3)
    d_minus, d_plus = (float(v) for v in range_bounds(d0, d1, d2, gamma))
    return Construction(A, B, E, t_minus * r3, t_plus * r3, r3, float(gamma), d_minus, d_plus, float(t_minus),
                        float(t_plus), float(gradient_change(d0, d1, d2, gamma)), bn / bu)


def bounds_construction(ax, c: Construction, letters="ABEFG"):
    """Fig. 6: rays, A, B, E, the frame along AB, the two predicted lines, F (d⁻) and G (d⁺).

    ``letters`` names the points A, B, E, F, G (the paper's names).  Returns the placed labels."""
    O = np.zeros(2)
    pts = np.array([c.A, c.B, c.E, c.F, c.G])
    far = 1.08 * max(np.linalg.norm(p) for p in pts)
    for k, (p, name) in enumerate(((c.A, "d_i"), (c.B, "d_{i+1}"), (c.E, "d_{i+2}"))):
        ax.plot([0, p[0]], [0, p[1]], "-", lw=0.8, color="0.45")
        mid = 0.55 * p
        ax.annotate(f"${name}$", mid, textcoords="offset points", xytext=(0, 3), ha="center", va="bottom",
                    fontsize=8, color="0.3")
    ax.plot([0, far * c.ray[0]], [0, far * c.ray[1]], "-", lw=0.8, color="0.45")
    ax.annotate("next ray ($d_{i+3}$, bearing 3γ)", 0.55 * far * c.ray, textcoords="offset points", xytext=(0, 3),
                ha="center", va="bottom", rotation=np.degrees(3 * c.gamma), rotation_mode="anchor", fontsize=7,
                color="0.3")
    # the sampled surface and its frame along AB
    ax.plot(*np.array([c.A, c.B, c.E]).T, "-", lw=2.0, color="k", label="sampled surface A–B–E")
    u = (c.B - c.A) / np.linalg.norm(c.B - c.A)
    n = np.array([u[1], -u[0]])
    L = 0.35 * np.linalg.norm(c.B - c.A)
    o = c.A + 0.6 * L * n  # the frame's origin drawn beside A so that x_s does not hide AB
    for vec, lab in ((u, "$x_s$ (along AB)"), (n, "$y_s$")):
        ax.annotate("", o + 1.6 * L * vec, o, arrowprops=dict(arrowstyle="->", color="tab:purple", lw=1.0))
        ax.annotate(lab, o + 1.7 * L * vec, fontsize=8, color="tab:purple")
    # the two predicted lines from E, drawn a little past the next ray
    for end, style, col, lab in ((c.F, "--", "tab:blue", "gradient 0 (change −Δ) → F, $d^-$ (Eq. 2)"),
                                 (c.G, "--", "tab:red", "gradient 2Δ (change +Δ) → G, $d^+$ (Eq. 3)")):
        seg = end - c.E
        ax.plot(*np.array([c.E, c.E + 1.25 * seg]).T, style, lw=1.2, color=col, label=lab)
    # BE continued (gradient Δ) for reference
    be = c.E - c.B
    ax.plot(*np.array([c.E, c.E + be]).T, ":", lw=1.0, color="0.4", label="BE continued (gradient Δ)")
    ax.plot(*np.array([c.F, c.G]).T, "-", lw=3.0, color="tab:green", alpha=0.6, label="FG: bounds on $d_{i+3}$")
    pts = np.array([c.A, c.B, c.E, c.F, c.G])
    ax.plot(*pts.T, "o", ls="none", color="k", ms=4, gid="markers:points")
    ax.plot(*O, "^", color="k", ms=9)
    ax.annotate("sensor", O, textcoords="offset points", xytext=(0, -7), ha="center", va="top", fontsize=7)
    ax.margins(x=0.16, y=0.1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.25)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=6.5, frameon=False)
    from gradedge.experiments.viz.labels import place_labels

    # right of the surface first: the rays and the predicted lines run to its left
    return place_labels(ax, pts, list(letters), marker_size=4.0, fontsize=9,
                        directions=(0, -45, 45, -90, 90, 180, -135, 135))


def letter_features(ax, bearings, ranges, indices, selected, letters):
    """Letter the features inside ``selected`` with ``letters`` in order of scan angle,
    each placed clear of the others and of every marker (:func:`gradedge.experiments.viz.labels.place_labels`).

    bearings, ranges : (n,) float; indices : (m,) int feature samples; selected : (n,) bool;
    letters : sequence of str, one per selected feature.  Returns the placed labels.
    """
    from gradedge.experiments.viz.labels import place_labels

    idx = [int(i) for i in indices if selected[int(i)]]
    if len(letters) != len(idx):
        raise ValueError(f"letter_features: {len(letters)} letters for {len(idx)} features")
    if not idx:
        return []
    xy = np.column_stack([np.asarray(bearings)[idx], np.asarray(ranges)[idx]])
    return place_labels(ax, xy, list(letters), marker_size=8.0, fontsize=7.5, color="k")


def caption_below(fig, text: str, width: int = 120, fontsize: float = 7.5):
    """Write ``text`` (wrapped at ``width`` characters per paragraph) just under the lowest axes."""
    paras = [textwrap.fill(p, width) for p in text.split("\n")]
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    inv = fig.transFigure.inverted()
    bottom = min(inv.transform(ax.get_tightbbox(renderer))[0, 1] for ax in fig.axes) if fig.axes else 0.0
    fig.text(0.01, bottom - 0.01, "\n".join(paras), ha="left", va="top", fontsize=fontsize,
             family="sans-serif")
