"""Detector plugins: the public base class, ``module:Class`` names, entry points, errors.

The example of docs/plugins.md is run as printed; plugins defined here are found
through a module in tmp_path on sys.path and through a tiny installed distribution
(a ``.dist-info`` folder in tmp_path on sys.path, which importlib.metadata reads).
"""

from __future__ import annotations

import math
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

import gradedge as ge
from gradedge.experiments.cli import main
from gradedge.experiments.tools.compare import COLUMNS, compare_scene
from gradedge.experiments.config import ConfigError, DetectorConfig, ExperimentConfig
from tests.helpers import plane_ranges

DOC = Path(__file__).resolve().parents[2] / "docs" / "plugins.md"
GAMMA = 0.01

PLUGINS = '''
import math

import gradedge as ge


class Never(ge.Detector):
    """Never fires (a plugin twin of the null control)."""

    name = "never"
    kinds = ()

    def __init__(self, angle_increment, gate=1.0, range_min=0.0, range_max=math.inf):
        super().__init__(angle_increment, gate, range_min, range_max)

    def reset_track(self):
        pass

    def step(self, k, r, variance):
        return None


class Raises(Never):
    name = "raises"

    def step(self, k, r, variance):
        if k >= 7:
            raise ZeroDivisionError("boom")


class BadReturn(Never):
    name = "bad_return"

    def step(self, k, r, variance):
        return 3.0


class UndeclaredKind(Never):
    name = "undeclared"
    kinds = ("jump",)

    def step(self, k, r, variance):
        return "corner", None


class EarlyBird(Never):
    name = "early_bird"
    kinds = ("corner",)

    def step(self, k, r, variance):
        return "corner", None


class BadD(Never):
    name = "bad_d"
    kinds = ("jump",)

    def step(self, k, r, variance):
        return ("jump", ge.Trace(D="large")) if k > 3 else None


class Corners(Never):
    """A corner at samples 5, 15, 25, ..."""

    name = "corners"
    kinds = ("corner",)

    def step(self, k, r, variance):
        return ("corner" if k % 10 == 5 else None), ge.Trace(D=float(k % 10 == 5), phase=2)


class Everywhere(Never):
    """A jump at every sample but each run's first, all of one strength."""

    name = "everywhere"
    kinds = ("jump",)

    def reset_track(self):
        self.started = False

    def step(self, k, r, variance):
        first, self.started = not self.started, True
        return None if first else ("jump", ge.Trace(D=1.0, phase=2))


class ExitsInInit(Never):
    def __init__(self, angle_increment, gate=1.0, range_min=0.0, range_max=math.inf):
        import sys

        sys.exit(0)


def make_never(angle_increment, gate=1.0, range_min=0.0, range_max=math.inf):
    return Never(angle_increment, gate, range_min, range_max)


def make_list(angle_increment, gate=1.0):
    return []


def make_raises(angle_increment, gate=1.0):
    raise RuntimeError("no licence")


NOT_A_DETECTOR = 42


class NotADetector:
    pass
'''


def _doc_code() -> str:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    assert len(blocks) == 1, "docs/plugins.md has one Python example"
    return blocks[0]


@pytest.fixture
def plugin_path(tmp_path, monkeypatch):
    """tmp_path on sys.path with the docs' example (range_step.py) and this file's plugins (myplugins.py)."""
    (tmp_path / "range_step.py").write_text(_doc_code(), encoding="utf-8")
    (tmp_path / "myplugins.py").write_text(PLUGINS, encoding="utf-8")
    (tmp_path / "broken_plugin.py").write_text("import a_module_that_is_not_there\n", encoding="utf-8")
    (tmp_path / "exiting_plugin.py").write_text("import sys\nsys.exit(0)\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


@pytest.fixture
def installed(plugin_path):
    """A distribution 'gradedge-testplugins' installed in plugin_path with entry points."""
    info = plugin_path / "gradedge_testplugins-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: gradedge-testplugins\nVersion: 0.1\n",
                                   encoding="utf-8")
    (info / "entry_points.txt").write_text(textwrap.dedent("""\
        [gradedge.detectors]
        stepper = range_step:RangeStep
        never = myplugins:Never
        broken = broken_plugin:Thing
        gradient = myplugins:Never
        """), encoding="utf-8")
    return info


def _room():
    # a wall with a corner and a jump (as in tests/unit/gradedge/test_baselines.py), and three invalid samples
    b = np.arange(290) * GAMMA
    r = np.where(b < 0.4, plane_ranges(10.0, 0.3, b), plane_ranges(6.0, 1.4, b))
    r[200:] += 3.0
    r[[100, 101, 250]] = [math.inf, math.nan, -1.0]
    rng = np.random.default_rng(1)
    return r + rng.normal(0.0, 0.01, r.size), np.full(r.size, 1e-4)


def test_docs_example_runs_as_printed_and_matches_range_jump(plugin_path):
    spec = ge.resolve_detector("range_step:RangeStep")
    assert spec.origin == "range_step:RangeStep" and spec.kinds == ("jump",)
    r, v = _room()
    mine = ge.detect(r, v, GAMMA, detector="range_step:RangeStep", gate=0.3)
    ref = ge.DETECTORS["range_jump"](GAMMA, gate=0.3).run(r, v)
    assert mine.indices.size >= 2 and [e.kind for e in mine.features] == ["jump"] * mine.indices.size
    assert repr(mine.events) == repr(ref.events)
    for field in ("D", "lower", "upper", "d_minus", "d_plus", "s_minus", "s_plus", "phase"):
        assert np.array_equal(getattr(mine, field), getattr(ref, field), equal_nan=True), field
    # on-line, in chunks, the same events
    det = spec.make(GAMMA, gate=0.3)
    chunked = det.feed(r[:333], v[:333]) + det.feed(r[333:], v[333:])
    assert repr(chunked) == repr(ref.events)


def test_compare_runs_module_plugins_never_firing_one_scores_like_null(plugin_path, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["compare", "--scene", "built_up", "--detectors", "range_step:RangeStep,myplugins:Never,range_jump",
                 "--set", "experiment.chance_draws=5", "--out", str(out), "--quiet"])
    assert code == 0, capsys.readouterr().err
    import csv

    rows = {r["detector"]: r for r in csv.DictReader((out / "latest" / "compare.csv").open())}
    assert list(rows) == ["null", "range_step:RangeStep", "myplugins:Never", "range_jump"]
    metrics = [c for c in COLUMNS if c not in ("detector", "ms_per_scan")]
    assert {c: rows["myplugins:Never"][c] for c in metrics} == {c: rows["null"][c] for c in metrics}
    assert {c: rows["range_step:RangeStep"][c] for c in metrics} == {c: rows["range_jump"][c] for c in metrics}
    assert int(rows["range_jump"]["gain_all"]) > 0  # so that equal rows say something


def test_entry_point_plugins_run_in_compare_and_are_listed(installed, capsys):
    spec = ge.resolve_detector("stepper")
    assert "gradedge-testplugins" in spec.origin and spec.factory.__name__ == "RangeStep"
    result = compare_scene(ExperimentConfig(scene="built_up", chance_draws=5), ["never", "stepper", "range_jump"])
    rows = {r["detector"]: r for r in result.rows}
    assert list(rows) == ["null", "never", "stepper", "range_jump"]
    metrics = [c for c in COLUMNS if c not in ("detector", "ms_per_scan")]
    assert {c: rows["never"][c] for c in metrics} == {c: rows["null"][c] for c in metrics}
    assert {c: rows["stepper"][c] for c in metrics} == {c: rows["range_jump"][c] for c in metrics}
    # a built-in name wins over a plugin's
    assert ge.resolve_detector("gradient").factory is ge.GradientEdgeDetector
    assert main(["list", "detectors"]) == 0
    out = capsys.readouterr().out
    lines = {line.split()[0]: line for line in out.splitlines()}
    assert "built-in" in lines["range_jump"] and "jump" in lines["range_jump"]
    assert "corner,line_end" in lines["split_merge"]
    assert "gradedge-testplugins" in lines["stepper"] and "range_step:RangeStep" in lines["stepper"]
    assert "broken_plugin:Thing" in lines["broken"]  # listed, not loaded
    assert "shadowed" in [line for line in out.splitlines() if "myplugins:Never" in line and
                          line.startswith("gradient")][0]


def test_broken_entry_point_names_plugin_and_distribution(installed, capsys):
    with pytest.raises(ge.PluginError, match=r"plugin 'broken' from distribution 'gradedge-testplugins' failed to "
                                             r"load: ModuleNotFoundError: .*a_module_that_is_not_there"):
        ge.resolve_detector("broken")
    assert main(["repeatability", "--scene", "small", "--detector", "broken", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("gradedge: error:") and "failed to load" in err and len(err.splitlines()) == 1


def test_unknown_names_list_builtins_and_plugins(installed):
    with pytest.raises(ge.UnknownDetectorError, match=r"known detectors: .*range_jump.*stepper"):
        ge.resolve_detector("sobel")
    with pytest.raises(ConfigError, match=r"\[detector\]: name: unknown detector 'sobel'"):
        DetectorConfig(name="sobel")
    with pytest.raises(ValueError, match="unknown detector.*sobel.*known detectors"):
        compare_scene(ExperimentConfig(scene="small"), ["gradient", "sobel"])


def test_two_plugins_of_one_name_are_an_error(installed):
    other = installed.parent / "other_plugins-1.0.dist-info"
    other.mkdir()
    (other / "METADATA").write_text("Metadata-Version: 2.1\nName: other-plugins\nVersion: 1.0\n", encoding="utf-8")
    (other / "entry_points.txt").write_text("[gradedge.detectors]\nstepper = myplugins:Never\n", encoding="utf-8")
    with pytest.raises(ge.PluginError, match="more than one plugin.*gradedge-testplugins.*other-plugins|"
                                             "more than one plugin.*other-plugins.*gradedge-testplugins"):
        ge.resolve_detector("stepper")


@pytest.mark.parametrize("name, message", [
    ("broken_plugin:Thing", r"module 'broken_plugin' failed to import: ModuleNotFoundError"),
    ("myplugins:Missing", r"module 'myplugins' has no attribute 'Missing'"),
    ("myplugins:NotADetector", r"not a subclass of gradedge.Detector"),
    ("myplugins:NOT_A_DETECTOR", r"is a int; expected a subclass of gradedge.Detector or a factory"),
    (":Never", r"expected module:Class"),
])
def test_bad_module_names(plugin_path, name, message):
    with pytest.raises(ge.GradedgeError, match=message):
        ge.resolve_detector(name)


def test_factories_and_wrong_factory_results(plugin_path):
    r, v = _room()
    assert ge.detect(r, v, GAMMA, detector="myplugins:make_never").indices.size == 0
    with pytest.raises(ge.PluginError, match=r"'myplugins:make_list' \(myplugins:make_list\) made a list"):
        ge.make_detector("myplugins:make_list", GAMMA)
    with pytest.raises(ConfigError, match="made a list"):
        DetectorConfig(name="myplugins:make_list")
    with pytest.raises(ge.PluginError, match="failed to construct: RuntimeError: no licence"):
        ge.make_detector("myplugins:make_raises", GAMMA)
    with pytest.raises(ge.GradedgeError, match="bad parameters for detector 'myplugins:Never'.*width"):
        ge.make_detector("myplugins:Never", GAMMA, width=3)
    with pytest.raises(ConfigError, match=r"\[detector.params\]: width: not a parameter of detector"):
        DetectorConfig(name="myplugins:Never", params={"width": 3})


def test_step_errors_are_named(plugin_path, tmp_path, capsys):
    r, v = _room()
    with pytest.raises(ge.PluginError, match=r"detector 'raises' \(myplugins.Raises\) failed in step\(\) at sample 7: "
                                             r"ZeroDivisionError: boom"):
        ge.detect(r, v, GAMMA, detector="myplugins:Raises")
    with pytest.raises(ge.PluginError, match=r"returned 3.0; expected \(kind or None, Trace or None\)"):
        ge.detect(r, v, GAMMA, detector="myplugins:BadReturn")
    with pytest.raises(ge.PluginError, match=r"returned the kind 'corner'; expected None or one of its kinds"):
        ge.detect(r, v, GAMMA, detector="myplugins:UndeclaredKind")
    with pytest.raises(ge.PluginError, match=r"'corner' feature at sample 0, the first sample of a run"):
        ge.detect(r, v, GAMMA, detector="myplugins:EarlyBird")
    with pytest.raises(ge.PluginError, match=r"returned trace.D = 'large'; expected a number"):
        ge.detect(r, v, GAMMA, detector="myplugins:BadD")
    # the CLI: one line, exit 2, before any result folder appears
    out = tmp_path / "res"
    assert main(["repeatability", "--scene", "small", "--detector", "myplugins:Raises", "--no-figures", "--quiet",
                 "--set", "experiment.chance_draws=3", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(r"failed in step\(\) at sample \d+: ZeroDivisionError: boom", err)
    assert not (out / "latest").exists()


def test_point_kinds_are_the_sample_itself_and_traces_are_kept(plugin_path):
    r, v = _room()
    res = ge.detect(r, v, GAMMA, detector="myplugins:Corners")
    feats = res.features
    assert feats and all(e.kind == "corner" and e.last_index == e.next_index == e.index and e.D == 1.0
                         for e in feats)
    assert all(e.index % 10 == 5 for e in feats) and res.indices.tolist() == [e.index for e in feats]
    valid = np.isfinite(r) & (r >= 0)
    assert np.all(res.phase[valid] == 2) and np.all(res.phase[~valid] == 0)
    # the first sample after a gap carries its resume; features never land on invalid samples
    assert all(valid[i] for i in res.indices)


def test_kinds_must_be_feature_kinds():
    with pytest.raises(ge.PluginError, match="kinds must be a tuple of feature kinds"):
        type("Bad", (ge.Detector,), {"kinds": ("edge",)})
    with pytest.raises(ge.PluginError, match="kinds must be a tuple"):
        type("Bad", (ge.Detector,), {"kinds": "jump"})
    with pytest.raises(ge.PluginError, match="kinds must be a tuple.*got None"):  # not iterable: no TypeError
        type("Bad", (ge.Detector,), {"kinds": None})


#: What each built-in finds, by what its test measures.
BUILTIN_KINDS = {"gradient": {"gradient"}, "unscented": {"gradient"}, "planar": {"gradient"},
                 "range_jump": {"jump"}, "breakpoint": {"jump"}, "curvature": {"corner"},
                 "split_merge": {"corner", "line_end"}, "null": set(), "random": {"random"}}


@pytest.mark.parametrize("name", sorted(ge.DETECTORS))
def test_builtins_report_their_own_kinds(name):
    r, v = _room()
    cls = ge.DETECTORS[name]
    assert set(cls.kinds) == BUILTIN_KINDS[name]
    res = ge.detect(r, v, GAMMA, detector=name, **({"rate": 0.05} if name == "random" else {}))
    assert {e.kind for e in res.features} == BUILTIN_KINDS[name]  # the room has a corner and a jump
    assert res.indices.tolist() == [e.index for e in res.features]
    for e in res.features:  # the sides of a break span two samples, a point kind is one
        assert (e.last_index == e.next_index == e.index) == (e.kind in ge.events.POINT_KINDS)


def test_detect_and_sweep_take_module_plugins(plugin_path, tmp_path, capsys):
    scan = tmp_path / "scan.npz"
    assert main(["scan", "--scene", "built_up", "--out", str(scan)]) == 0
    assert main(["detect", str(scan), "--detector", "range_step:RangeStep", "--out", str(tmp_path / "d1")]) == 0
    assert main(["detect", str(scan), "--detector", "range_jump", "--out", str(tmp_path / "d2")]) == 0
    capsys.readouterr()
    mine = (tmp_path / "d1" / "latest" / "events.csv").read_text()
    assert mine == (tmp_path / "d2" / "latest" / "events.csv").read_text() and ",jump," in mine
    spec = tmp_path / "spec.toml"
    spec.write_text('[sweep]\nscene = "built_up"\nseeds = [0]\n'
                    'set = ["experiment.chance_draws=3", "detector.name=range_step:RangeStep"]\n'
                    '[sweep.grid]\n"detector.gate" = [0.3, 1.0]\n', encoding="utf-8")
    out = tmp_path / "sweep"
    assert main(["sweep", str(spec), "--workers", "0", "--out", str(out), "--quiet", "--no-figures"]) == 0
    import csv

    rows = list(csv.DictReader((out / "trials.csv").open()))
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)
    assert 'name = "range_step:RangeStep"' in (out / "best.toml").read_text()


def test_figures_take_a_plugin_detector(plugin_path, tmp_path, monkeypatch, capsys):
    """The flag reaches the figures' detector (the drawing itself, 30 s, is tests/integration/test_figures.py's)."""
    from gradedge.experiments.viz import figures_run

    seen = []

    def fake_make_figures(out_dir, config=None, progress=None):
        seen.append(config.detector)
        return []

    monkeypatch.setattr(figures_run, "make_figures", fake_make_figures)
    for argv in (["--detector", "range_step:RangeStep"], ["--detector", "unscented"], []):
        assert main(["figures", *argv, "--quiet", "--out", str(tmp_path / "f")]) == 0, capsys.readouterr().err
    assert [(d.name, d.gate) for d in seen] == [("range_step:RangeStep", 0.5), ("unscented", 9.0), ("gradient", 9.0)]
    assert main(["figures", "--detector", "myplugins:Missing", "--quiet", "--out", str(tmp_path / "f")]) == 2
    assert "has no attribute 'Missing'" in capsys.readouterr().err


VANDAL = '''
import math

import gradedge as ge


class Vandal(ge.Detector):
    """Writes into the scan it is given."""

    name = "vandal"
    kinds = ()

    def __init__(self, angle_increment, gate=1.0, range_min=0.0, range_max=math.inf):
        super().__init__(angle_increment, gate, range_min, range_max)

    def reset_track(self):
        pass

    def step(self, k, r, variance):
        return None

    def run(self, ranges, variances):
        ranges[:] = 1.0
        return super().run(ranges, variances)
'''


def test_a_plugin_cannot_change_the_scans_other_detectors_see(tmp_path, monkeypatch, capsys):
    (tmp_path / "vandal.py").write_text(VANDAL, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    code = main(["compare", "--scene", "small", "--detectors", "vandal:Vandal,gradient",
                 "--set", "experiment.chance_draws=5", "--out", str(tmp_path / "out"), "--quiet"])
    assert code != 0 and "read-only" in capsys.readouterr().err
    assert not (tmp_path / "out" / "latest").exists()  # no result with gradient scored on vandalised scans


def test_scan_arrays_are_read_only_views_and_the_callers_stay_writable():
    ranges, variances = np.full(5, 3.0), np.full(5, 1e-4)
    scan = ge.Scan(ranges, variances, 0.0, GAMMA)
    for name in ("ranges", "variances"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(scan, name)[0] = 1.0
    ranges[0] = 4.0  # the caller's array is the scan's base: still writable, and seen through the view
    assert scan.ranges[0] == 4.0


TRACES = '''
import math
import sys

import gradedge as ge


class Tracer(ge.Detector):
    """Returns the trace its class attribute names at sample 5, a plain one elsewhere."""

    name = "tracer"
    kinds = ("jump",)
    bad = None

    def __init__(self, angle_increment, gate=1.0, range_min=0.0, range_max=math.inf):
        super().__init__(angle_increment, gate, range_min, range_max)

    def reset_track(self):
        pass

    def step(self, k, r, variance):
        return None, (self.bad() if k == 5 else ge.Trace(D=0.5, lower=r - 1, upper=r + 1, phase=2))


class Sequence(Tracer):
    bad = staticmethod(lambda: ge.Trace(D="abc", lower=[1, 2]))


class Absurd(Tracer):
    bad = staticmethod(lambda: ge.Trace(D=math.nan, lower=math.inf, upper=-1.0, phase=7))


class Inverted(Tracer):
    bad = staticmethod(lambda: ge.Trace(D=1.0, lower=5.0, upper=4.0, phase=2))


class Phase(Tracer):
    bad = staticmethod(lambda: ge.Trace(D=1.0, lower=4.0, upper=5.0, phase=7))


class NegativeVariance(Tracer):
    bad = staticmethod(lambda: ge.Trace(D=1.0, s_minus=-1e-4, phase=2))


class Exits(Tracer):
    def step(self, k, r, variance):
        if k >= 4:
            sys.exit(3)
        return None


class Fine(Tracer):
    bad = staticmethod(lambda: ge.Trace(D=math.nan, lower=-0.5, upper=math.inf, d_minus=math.inf, phase=1))


class FloatPhase(Tracer):
    bad = staticmethod(lambda: ge.Trace(D=1.0, lower=4.0, upper=5.0, phase=2.0))


class Huge(Tracer):
    bad = staticmethod(lambda: ge.Trace(D=10**400, phase=2))
'''


@pytest.mark.parametrize("name,field", [("Sequence", "D"), ("Absurd", "lower"), ("Inverted", "lower"),
                                        ("Phase", "phase"), ("NegativeVariance", "s_minus"), ("Huge", "D")])
def test_a_plugins_bad_trace_is_named_with_its_field_and_sample(tmp_path, monkeypatch, name, field):
    (tmp_path / "tracers.py").write_text(TRACES, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    r, v = _room()
    with pytest.raises(ge.PluginError, match=rf"detector 'tracer' \(tracers.{name}\): step\(\) at sample 5 "
                                             rf"returned trace.{field} = .*; expected"):
        ge.detect(r, v, GAMMA, detector=f"tracers:{name}")


def test_a_valid_unusual_trace_is_kept_as_given(tmp_path, monkeypatch):
    (tmp_path / "tracers.py").write_text(TRACES, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    r, v = _room()
    res = ge.detect(r, v, GAMMA, detector="tracers:Fine")
    assert math.isnan(res.D[5]) and res.lower[5] == -0.5 and res.upper[5] == math.inf and res.phase[5] == 1
    assert res.D[6] == 0.5 and res.phase[6] == 2
    assert ge.detect(r, v, GAMMA, detector="tracers:FloatPhase").phase[5] == 2  # the module's TRACK is 2.0


def test_a_plugin_calling_sys_exit_is_an_error_of_the_plugin(tmp_path, monkeypatch, capsys):
    (tmp_path / "tracers.py").write_text(TRACES, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    r, v = _room()
    with pytest.raises(ge.PluginError, match=r"failed in step\(\) at sample \d+: it called sys.exit\(3\)"):
        ge.detect(r, v, GAMMA, detector="tracers:Exits")
    out = tmp_path / "res"
    assert main(["repeatability", "--scene", "small", "--detector", "tracers:Exits", "--no-figures", "--quiet",
                 "--set", "experiment.chance_draws=3", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "sys.exit(3)" in err and "tracers.Exits" in err


def test_check_of_a_saved_run_does_not_import_its_plugin(tmp_path, monkeypatch, capsys):
    """A saved run's config.toml may name module:Class; check reads metrics only and
    never runs that module (the trust model of docs/plugins.md)."""
    import sys

    from gradedge.experiments import cli

    marker = tmp_path / "imported"
    (tmp_path / "trapmod.py").write_text(f"open({str(marker)!r}, 'w').close()\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    code = cli.main(["repeatability", "--scene", "small", "--quiet", "--no-figures", "--set",
                     "experiment.chance_draws=3", "--out", str(tmp_path / "r")])
    assert code == 0, capsys.readouterr().err
    run = tmp_path / "r" / "latest"
    config = run / "config.toml"
    config.write_text(config.read_text(encoding="utf-8").replace('name = "gradient"', 'name = "trapmod:Det"'),
                      encoding="utf-8")
    assert "trapmod:Det" in config.read_text(encoding="utf-8")
    golden = tmp_path / "golden.toml"
    assert cli.main(["check", str(run), "--golden", str(golden), "--update"]) == 0
    assert cli.main(["check", str(run), "--golden", str(golden)]) == 0, capsys.readouterr().err
    assert not marker.exists() and "trapmod" not in sys.modules
    # the same module named where a config is checked does run: it is code
    assert cli.main(["repeatability", "--config", str(config), "--quiet", "--no-figures", "--out",
                     str(tmp_path / "x")]) == 2
    assert marker.exists()
    sys.modules.pop("trapmod", None)
