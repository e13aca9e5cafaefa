"""One of the paper's figures drawn from its data, and its caption.

The data is a :class:`~gradedge.experiments.viz.figures.FigureData`.
"""

from __future__ import annotations

from gradedge.experiments.viz.figures import CONSTRUCTION, POINT_LETTERS, FigureData, in_window, ladar_text, pose_text

__all__ = ["render", "caption_text"]


def caption_text(fd: FigureData) -> str:
    """The caption of a figure: the paper's, then how this one was made (two paragraphs)."""
    cap, spec = fd.caption, fd.spec
    head = f"Fig. {spec.number} (paper): {spec.paper_caption}"
    if spec.kind == "construction":
        c = CONSTRUCTION
        con = fd.construction
        body = (f"Reproduced with d_i = {c['d_i']:g} m, d_i+1 = {c['d_i1']:g} m, d_i+2 = {c['d_i2']:g} m, "
                f"γ = {c['gamma_deg']:g}°: Δ = {con.delta:.4f}; Eq. 2 d⁻ = {con.d_minus:.4f} m (F), Eq. 3 "
                f"d⁺ = {con.d_plus:.4f} m (G); by line intersection {con.t_minus:.4f} m and {con.t_plus:.4f} m. "
                "y_s points away from the sensor (the sign convention of gradient_change).")
        return head + "\n" + body
    from gradedge.sim import LadarConfig

    lcfg = LadarConfig.from_dict(cap["ladar"])
    if spec.kind == "repeat":
        where = f"scene '{cap['scene']}', {len(cap['poses'])} poses " + ", ".join(pose_text(p) for p in cap["poses"])
    else:
        where = f"scene '{cap['scene']}', pose {cap['pose_index']} {pose_text(cap['pose'])}"
    body = (f"Simulated: {where}; ladar {ladar_text(lcfg)}; "
            + (f"random stream {cap['rng']}" if cap["rng"] else "no randomness") + ".")
    if cap.get("detector"):
        d = cap["detector"]
        body += f" Detector {d['detector']} (gate D > {d['gate']:g}, update {d.get('update', '-')})"
        if spec.kind == "repeat":
            body += (f"; {cap['groups_all_poses']} groups found from all {len(cap['poses'])} poses within "
                     f"{cap['radius_m']:g} m (the paper: {cap['paper_all_poses']}), {cap['groups_two_to_n_minus_one']} "
                     f"from 2-{len(cap['poses']) - 1}.")
        else:
            body += f", {cap['features_shown']} of {cap['features_in_scan']} features shown."
    if cap.get("letters") and spec.kind == "bounds":
        body += f" Features lettered {cap['letters'][0]}-{cap['letters'][-1]} in order of scan angle."
    if cap.get("objects"):
        body += (" Objects: " + ", ".join(f"{k} {v['paper']} (object '{v['object']}', {v['kind']})"
                                          for k, v in cap["objects"].items()) + ".")
    if cap.get("note"):  # with the gate's σ filled in (figures.figure_data)
        body += " " + cap["note"]
    return head + "\n" + body


def _label_objects(ax, fd):
    from gradedge.experiments.viz.labels import place_labels

    objs = fd.caption.get("objects") or {}
    if not objs:
        return []
    return place_labels(ax, [v["label_at_m"] for v in objs.values()], list(objs), marker_size=0.0, fontsize=10,
                        directions=(135, 45, -135, -45, 90, -90, 180, 0))


def _legend_above(top, *others):
    """One legend above the ``top`` axes for the lines of all the panels (a label once),
    instead of one inside each panel, where it hides data."""
    handles, labels = [], []
    for ax in (top, *others):
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
        if ax.get_legend() is not None:
            ax.get_legend().remove()
    top.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=3, frameon=False, fontsize=6.5)


def render(fd: FigureData, options=None):
    """Draw one figure (a matplotlib Figure on an Agg canvas), letters placed, caption
    under it only if ``options.caption_in_figure``.  Call inside
    :func:`gradedge.experiments.viz.figure_output.paper_style` to draw and save in the paper style."""
    import numpy as np

    from gradedge.experiments.viz import paper_figures_plots as pp
    from gradedge.experiments.viz.figure_output import TEXT_WIDTH_IN, FigureOptions
    from gradedge.experiments.viz.plots import new_figure, plan_view, range_bearing, repeat_view

    options = options or FigureOptions()
    spec = fd.spec
    w = TEXT_WIDTH_IN
    if spec.kind == "gradient":
        fig, (ax_r, ax_d) = new_figure(2, 1, figsize=(w, 0.62 * w), sharex=True,
                                       gridspec_kw={"height_ratios": [1.2, 1.0], "hspace": 0.08})
        scan = fd.scan
        sel = in_window(scan.bearings, fd.window)
        b = np.where(sel, scan.bearings, np.nan)
        r = np.where(sel & scan.valid, scan.ranges, np.nan)
        ref = None if fd.reference is None else tuple(np.where(sel, a, np.nan) for a in fd.reference)
        v = np.flatnonzero(scan.valid & sel)
        marks = [(float(scan.bearings[v[0]]), "first / last return"), (float(scan.bearings[v[-1]]),
                                                                     "first / last return")] if v.size else []
        lim = None
        if spec.reference is None:  # noise-free: a fixed scale, the rounding-level values named in the legend
            lim = max(pp.clip_limit(fd.delta, quantile=1.0, factor=1.3), 0.1)
        label = "range (line of sight, noise-free)" if spec.reference is None else "range (AMCW noise)"
        pp.range_and_gradient(ax_r, ax_d, b, r, np.where(sel, fd.delta, np.nan), reference=ref, marks=marks,
                              label=label, ylim_delta=lim)
        ax_d.set_xlim(*fd.window)
        _legend_above(ax_r, ax_d)
    elif spec.kind == "construction":
        fig, ax = new_figure(figsize=(w, 0.55 * w))
        fig.subplots_adjust(left=0.08, right=0.62)  # the legend right of the axes
        pp.bounds_construction(ax, fd.construction, letters=POINT_LETTERS[6])
    elif spec.kind == "plan":
        fig, ax = new_figure(figsize=(w, 0.72 * w))
        plan_view(ax, fd.repeat.runs[0], gate=fd.caption["detector"]["gate"], limits=True)
        _label_objects(ax, fd)
    elif spec.kind == "repeat":
        fig, ax = new_figure(figsize=(w, 0.72 * w))
        repeat_view(ax, fd.repeat, title=False)
        # below the axes: inside, any corner hides groups of this scene
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, fontsize=6.5, frameon=False)
        _label_objects(ax, fd)
    else:
        fig, (ax, ax_g) = new_figure(2, 1, figsize=(w, 0.66 * w), sharex=True,
                                     gridspec_kw={"height_ratios": [2.0, 1.0], "hspace": 0.08})
        scan, det = fd.scan, fd.detection
        sel = in_window(scan.bearings, fd.window)
        range_bearing(ax, scan, det, window=fd.window, gate=fd.caption["detector"]["gate"])
        ax.set_xlabel("")
        if fd.window is not None:
            ax.set_xlim(*fd.window)
            r = scan.ranges[sel & scan.valid]
            if r.size:
                pad = 0.15 * (r.max() - r.min()) + 0.5
                ax.set_ylim(max(0.0, r.min() - pad), r.max() + pad)
        else:
            ax.set_xlim(scan.bearings[0], scan.bearings[-1])
        ax.grid(alpha=0.25)
        pp.gate_margins(ax_g, scan.bearings, np.where(scan.valid, scan.ranges, np.nan), det.lower, det.upper,
                        det.indices, sel)
        _legend_above(ax, ax_g)
        if spec.lettered:
            pp.letter_features(ax, scan.bearings, scan.ranges, det.indices, sel, fd.caption["letters"])
    if options.caption_in_figure:
        pp.caption_below(fig, caption_text(fd), width=115, fontsize=6.5)
    return fig
