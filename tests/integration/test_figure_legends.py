"""The run figures' legends: outside the data they describe."""

from __future__ import annotations


def test_no_run_figure_puts_its_legend_over_the_data(tmp_path):
    """Every legend of the repeatability run's figures (and the 3-D plan's) lies outside
    its axes, so it hides no plotted point (a star at (23, 37.5) was under Fig. 12's)."""
    from gradedge.experiments.config import ExperimentConfig
    from gradedge.experiments.pipeline.scene_run import run_repeatability
    from gradedge.experiments.viz import plots

    result = run_repeatability(ExperimentConfig(scene="paper_outdoor", chance_draws=5))
    drawers = [
        lambda ax: plots.plan_view(ax, result.runs[0]),
        lambda ax: plots.repeat_view(ax, result),
        lambda ax: plots.range_bearing(ax, result.runs[0].scan, result.runs[0].detection),
    ]
    for draw in drawers:
        fig, ax = plots.new_figure(figsize=(6, 4))
        draw(ax)
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        legend, frame = ax.get_legend().get_window_extent(renderer), ax.get_window_extent(renderer)
        assert legend.x0 >= frame.x1 or legend.y1 <= frame.y0 or legend.y0 >= frame.y1, (legend, frame)
    fig, axes = plots.new_figure(1, 2, figsize=(6, 3))
    plots.truth_curve_view(axes, result.metrics()["truth"])
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    assert axes[1].get_legend().get_window_extent(r).x0 >= axes[1].get_window_extent(r).x1
    assert axes[0].get_legend() is None and axes[1].get_title() == ""


def test_a_notes_sigma_follows_the_gate():
    from gradedge.experiments.viz.figures import FIGURES, figure_note

    # the notes said 3σ whatever the gate, while the legend said 4σ at gate 16
    noted = [f for f in FIGURES if "{k}" in f.note]
    assert {f.number for f in noted} == {7, 11}
    for gate, k in ((9.0, "3"), (16.0, "4"), (12.25, "3.5")):
        for f in noted:
            text = figure_note(f, gate)
            assert "{k}" not in text and (f"{k}σ" in text or f"∓ {k}√s" in text), text
