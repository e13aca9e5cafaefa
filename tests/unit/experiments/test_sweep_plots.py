"""The sweep's summary plots: the points of the other swept keys told apart."""

import itertools

from gradedge.experiments.tools.sweep.spec import HEADLINE_METRICS, load_spec
from gradedge.experiments.tools.sweep.summary import summary_figure

TWO_KEYS = """
[sweep]
scene = "small"
[sweep.grid]
"detector.gate" = [4.0, 9.0, 16.0]
"features.side" = ["near", "far"]
"""


def _summary(spec):
    out = []
    for gate, side in itertools.product([4.0, 9.0, 16.0], ["near", "far"]):
        value = gate / 10 + (0.5 if side == "far" else 0.0)
        out.append({"point": (("detector.gate", gate), ("features.side", side)),
                    "metrics": {m: {"mean": value, "std": 0.01, "count": 1} for m in (*HEADLINE_METRICS, "objective")}})
    return out


def test_two_swept_keys_colour_each_panel_by_the_other(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text(TWO_KEYS, encoding="utf-8")
    spec = load_spec(path)
    fig = summary_figure(spec, _summary(spec), HEADLINE_METRICS[0])
    gate_ax, side_ax = fig.axes[:2]
    assert [t.get_text() for t in gate_ax.get_legend().get_texts()] == ["features.side = near", "features.side = far"]
    assert [t.get_text() for t in side_ax.get_legend().get_texts()] == [
        "detector.gate = 4.0", "detector.gate = 9.0", "detector.gate = 16.0"]
    # each colour is one series joined along x, the far side's 0.5 above the near side's
    lines = [ln for ln in gate_ax.get_lines() if ln.get_linestyle() == "-"]  # not the error bars' caps
    assert len(lines) == 2 and lines[0].get_color() != lines[1].get_color()
    assert list(lines[0].get_xdata()) == [4.0, 9.0, 16.0]
    assert [round(b - a, 6) for a, b in zip(lines[0].get_ydata(), lines[1].get_ydata())] == [0.5, 0.5, 0.5]
    # the legends sit outside the axes: no point under them
    fig.canvas.draw()
    for ax in (gate_ax, side_ax):
        assert ax.get_legend().get_window_extent().x0 >= ax.get_window_extent().x1
