"""The scripts of docs/examples run as printed (small settings)."""

import runpy
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[2] / "docs" / "examples"


def test_protocol_preview_runs_and_prints_every_detector(monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["protocol_preview.py", "--scene", "built_up", "--repeats", "2", "--draws", "10",
                                      "--detectors", "gradient,range_jump,null"])
    runpy.run_path(str(EXAMPLES / "protocol_preview.py"), run_name="__main__")
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("detector") and len(out) == 5  # header, three detectors, the oracle
    rows = {line.split()[0]: line for line in out[1:]}
    assert set(rows) == {"gradient", "range_jump", "null", "oracle"}
    assert "no features" in rows["null"] and "no features" not in rows["gradient"]
    assert "[" in rows["range_jump"].split("(")[0].split("]")[1]  # its paired difference against gradient


def test_one_scan_runs_and_writes_its_plot(tmp_path, monkeypatch, capsys):
    out = tmp_path / "scan.png"
    monkeypatch.setattr(sys, "argv", ["one_scan.py", "--scene", "built_up", "--out", str(out)])
    runpy.run_path(str(EXAMPLES / "one_scan.py"), run_name="__main__")
    printed = capsys.readouterr().out
    assert "1440 samples" in printed and "features" in printed
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000


def test_plot_scan_draws_each_layer_it_is_given():
    import numpy as np

    import gradedge as ge
    import gradedge.scenes as scenes
    import gradedge.sim as sim
    from gradedge.experiments.viz.scan_plot import plot_scan

    scene = scenes.load("built_up")
    with sim.World(scene) as world:
        scan = sim.Ladar().scan(world, scene.poses[0], np.random.default_rng(0))
    ax = plot_scan(scan)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["returns"]
    ax = plot_scan(scan, ge.detect_scan(scan), sim.scan_truth(scan, scene))
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[0] == "returns" and "truth" in labels and "features (gradient)" in labels
    assert "free edges (gap/resume)" in labels


def test_real_log_runs_on_a_log(tmp_path, monkeypatch, capsys):
    import gradedge.io as gio
    from tests.integration.test_real import make_scans

    log = tmp_path / "room.log"
    gio.write_carmen(log, make_scans(), no_return_code=81.91)
    monkeypatch.setattr(sys, "argv", ["real_log.py", "--log", str(log), "--max-windows", "2"])
    runpy.run_path(str(EXAMPLES / "real_log.py"), run_name="__main__")
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("sigma ") and "181 samples" in out[0]
    assert out[1].startswith("2 windows: kappa ") and "paper's count" in out[1]


def test_the_plugin_example_is_a_plugin_and_runs_the_experiment(tmp_path, monkeypatch, capsys):
    # run as a script: its folder is first on sys.path, so `range_step:RangeStep` imports
    monkeypatch.syspath_prepend(str(EXAMPLES))
    monkeypatch.setattr(sys, "argv", ["range_step.py", "--out", str(tmp_path)])
    runpy.run_path(str(EXAMPLES / "range_step.py"), run_name="__main__")
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("one scan of built_up: range_step ") and out[0].endswith("the same samples")
    assert int(out[0].split("range_step ")[1].split()[0]) > 0
    assert out[1].startswith("repeatability of range_step:RangeStep on built_up: kappa ")
    saved = (tmp_path / "latest-repeatability" / "config.toml").read_text()
    assert 'name = "range_step:RangeStep"' in saved and "gate = 0.3" in saved


def test_the_plugin_example_is_the_docs_class_word_for_word():
    # one class in two places (docs/plugins.md prints it, the example runs it): kept equal
    from tests.integration.test_plugins import _doc_code

    doc = _doc_code()
    cls = doc[doc.index("class RangeStep"):].rstrip()
    assert cls in (EXAMPLES / "range_step.py").read_text(encoding="utf-8")
