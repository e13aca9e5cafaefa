"""Detector plugins that fail or game the score: a sys.exit() while loading, a run() that
writes into the caller's arrays, a detector that fires everywhere with one strength.
The plugins come from tests/integration/test_plugins.py's module (its ``plugin_path``)."""

import textwrap

import numpy as np
import pytest

import gradedge as ge
from gradedge.experiments.cli import main
from tests.integration.test_plugins import plugin_path  # noqa: F401 - the fixture


@pytest.mark.parametrize("detector,words", [("exiting_plugin:Thing", "module 'exiting_plugin' failed to import: it "
                                                                     "called sys.exit(0)"),
                                            ("myplugins:ExitsInInit", "failed to construct: it called sys.exit(0)")])
def test_a_plugin_that_exits_while_loading_is_an_error_not_a_silent_pass(plugin_path, tmp_path, capsys, detector,
                                                                         words):
    # sys.exit(0) at import or in __init__ once ended gradedge with 0 and no table: a CI pass
    for argv in (["repeatability", "--scene", "small", "--detector", detector, "--no-figures"],
                 ["compare", "--scene", "small", "--detectors", f"gradient,{detector}"]):
        code = main([*argv, "--quiet", "--out", str(tmp_path / "out")])
        err = capsys.readouterr().err
        assert code == 2 and words in err and err.count("\n") == 1, err
    with pytest.raises(ge.PluginError, match=r"sys\.exit\(0\)"):
        ge.make_detector(detector, 0.01)


def test_a_plugin_firing_everywhere_with_one_strength_scores_near_chance(plugin_path, tmp_path, capsys):
    # ties in strength were broken by sample index: its 20 "strongest" were each scan's first
    # samples, the same bearings from every pose, and it scored 0.92 on built_up
    out = tmp_path / "out"
    code = main(["compare", "--scene", "built_up", "--detectors", "myplugins:Everywhere,range_jump",
                 "--out", str(out), "--quiet"])
    assert code == 0, capsys.readouterr().err
    import csv

    rows = {r["detector"]: r for r in csv.DictReader((out / "latest" / "compare.csv").open())}
    assert abs(float(rows["myplugins:Everywhere"]["kappa"])) < 0.15 < float(rows["range_jump"]["kappa"])


def test_a_plugin_that_writes_into_the_callers_arrays_cannot_and_is_named(plugin_path):
    (plugin_path / "writer_plugin.py").write_text(textwrap.dedent('''
        import gradedge as ge
        from myplugins import Never


        class Writer(Never):
            def run(self, ranges, variances):
                ranges[:] = 1.0
                return super().run(ranges, variances)
        '''), encoding="utf-8")
    r, v = np.full(20, 5.0), np.full(20, 1e-4)
    with pytest.raises(ge.PluginError, match=r"detector 'writer_plugin:Writer' failed in run\(\): ValueError: "
                                             r"assignment destination is read-only"):
        ge.detect(r, v, 0.01, detector="writer_plugin:Writer")
    assert (r == 5.0).all()  # once the caller's array was changed


def test_a_plugin_constructor_that_refuses_its_parameters_is_named_through_the_api(plugin_path, tmp_path, capsys):
    (plugin_path / "picky_plugin.py").write_text(textwrap.dedent('''
        from myplugins import Never


        class Picky(Never):
            def __init__(self, angle_increment, gate=1.0, range_min=0.0, range_max=float("inf"), scale=1.0):
                if scale <= 0:
                    raise ValueError("scale must be > 0")
                super().__init__(angle_increment, gate, range_min, range_max)
        '''), encoding="utf-8")
    # through Python it was a bare ValueError("scale must be > 0"), naming no detector
    with pytest.raises(ge.PluginError, match=r"^detector 'picky_plugin:Picky' refused its parameters: scale must "):
        ge.make_detector("picky_plugin:Picky", 0.01, scale=-1.0)
    assert ge.make_detector("picky_plugin:Picky", 0.01, scale=2.0).gate == 1.0
    # and through the program, once, not twice
    code = main(["repeatability", "--scene", "small", "--detector", "picky_plugin:Picky", "--set",
                 "detector.params.scale=-1", "--quiet", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("refused its parameters") == 1 and "scale must be > 0" in err, err


def test_the_callers_bad_arrays_and_a_nested_plugins_refusal_are_not_blamed_twice(plugin_path):
    (plugin_path / "nested_plugin.py").write_text(textwrap.dedent('''
        import gradedge as ge


        def nested(angle_increment, gate=1.0, range_min=0.0, range_max=float("inf")):
            return ge.make_detector("myplugins:Never", angle_increment, gate=-1.0)
        '''), encoding="utf-8")
    # a (2, 3) array is the caller's mistake: not "the plugin failed in run()"
    with pytest.raises(ge.GradedgeError, match="must be 1-D arrays of one length") as info:
        ge.detect(np.ones((2, 3)), np.ones((2, 3)), 0.01, detector="myplugins:Never")
    assert not isinstance(info.value, ge.PluginError)
    # a plugin that makes another, which refuses: its message once, not wrapped again
    with pytest.raises(ge.GradedgeError) as info:
        ge.make_detector("nested_plugin:nested", 0.01)
    assert str(info.value).count("refused its parameters") <= 1 and "gate" in str(info.value), str(info.value)


def test_a_plugin_failing_in_the_figures_is_named(plugin_path, tmp_path, capsys, monkeypatch):
    # the figures ran a plugin's run() directly: its error was an internal error, its writes
    # went into the scan's arrays
    from gradedge.experiments.viz import figures

    (plugin_path / "writer_fig.py").write_text(textwrap.dedent('''
        from myplugins import Never


        class Writer(Never):
            def run(self, ranges, variances):
                ranges[:] = 1.0
                return super().run(ranges, variances)
        '''), encoding="utf-8")
    monkeypatch.setattr(figures, "FIGURES", tuple(f for f in figures.FIGURES if f.number == 9))  # one scan's
    code = main(["figures", "--detector", "writer_fig:Writer", "--quiet", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert "detector 'writer_fig:Writer' failed in run(): ValueError: assignment destination is read-only" in err
