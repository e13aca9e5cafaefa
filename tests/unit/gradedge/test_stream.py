"""gradedge.stream: the one base class every detector is, and its whole-scan flag.

* every built-in (each name of ``gradedge.DETECTORS``) is a ``gradedge.Detector``, as a
  plugin is, and the base is one class whichever module it is reached from;
* ``whole_scan`` is True exactly for the detectors that need the whole scan (their
  features come from ``end_scan``), and it is what the harness asks: a detector that
  has an ``end_scan`` but says ``whole_scan = False`` is reset at the end of a sweep,
  one that says True has its ``end_scan`` called;
* the flag is checked when a class is made (a bool, and an ``end_scan`` to go with it).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import gradedge as ge
import gradedge.plugin
import gradedge.stream
from gradedge.baselines import ScanDetector

GAMMA = 0.01
#: Whether each built-in needs the whole scan before it decides.
WHOLE_SCAN = {"gradient": False, "unscented": False, "planar": False, "range_jump": False, "breakpoint": False,
              "curvature": True, "split_merge": True, "null": False, "random": False}


def test_there_is_one_detector_base():
    assert ge.Detector is gradedge.stream.Detector is gradedge.plugin.Detector
    assert not hasattr(gradedge.stream, "StreamDetector")


@pytest.mark.parametrize("name", sorted(ge.DETECTORS))
def test_every_built_in_is_a_gradedge_detector(name):
    cls = ge.DETECTORS[name]
    assert issubclass(cls, ge.Detector)
    det = ge.make_detector(name, GAMMA)
    assert isinstance(det, ge.Detector) and type(det) is cls
    assert isinstance(cls(GAMMA), ge.Detector)


def test_the_built_ins_classes_are_gradedge_detectors():
    for det in (ge.GradientEdgeDetector(GAMMA), ge.UnscentedGradientDetector(GAMMA), ge.PlanarEdgeDetector(GAMMA),
                ge.NullDetector(GAMMA), ge.RandomDetector(GAMMA), ge.GradientEdgeDetector(GAMMA, kernel="python")):
        assert isinstance(det, ge.Detector)


def test_whole_scan_per_detector():
    assert set(WHOLE_SCAN) == set(ge.DETECTORS)  # a new built-in must be listed here
    for name, want in WHOLE_SCAN.items():
        cls = ge.DETECTORS[name]
        assert cls.whole_scan is want, name
        assert ge.make_detector(name, GAMMA).whole_scan is want, name
        # the buffering base of the whole-scan baselines is what sets it
        assert issubclass(cls, ScanDetector) is want, name
    assert ge.Detector.whole_scan is False and ScanDetector.whole_scan is True


@pytest.mark.parametrize("name", sorted(WHOLE_SCAN))
def test_whole_scan_detectors_give_their_features_at_the_end_of_the_scan(name):
    # a corner of two walls and a jump: every built-in but null finds something
    b = np.arange(400) * GAMMA
    r = np.where(b < 2.0, 8.0 / np.cos(b - 1.0), 5.0)
    r[150:153] = np.nan
    v = np.full(r.size, 1e-6)
    det = ge.make_detector(name, GAMMA, **({"rate": 0.05} if name == "random" else {}))
    events = det.feed(r, v)
    features = [e for e in events if e.kind in ge.FEATURE_KINDS]
    if WHOLE_SCAN[name]:
        assert not features and [e.kind for e in events] == ["gap", "resume"]
        features = [e for e in det.end_scan().events if e.kind in ge.FEATURE_KINDS]
    assert bool(features) is (name != "null")
    assert [e.index for e in features] == [int(i) for i in ge.make_detector(
        name, GAMMA, **({"rate": 0.05} if name == "random" else {})).run(r, v).indices]


class CountsSamples(ge.Detector):
    """A plugin that fires nowhere; its end_scan reports one ``corner`` per scan, at the
    last valid sample, when it says it is whole-scan."""

    name = "counts_samples"
    kinds = ("corner",)

    def reset_track(self):
        pass

    def step(self, k, r, variance):
        self.last = (k, r)
        return None

    def end_scan(self):
        k, r = self.last
        self.reset()
        event = ge.Event(k, "corner", None, self.gate, r, k, r, k, r)
        return ge.DetectionResult(np.array([k]), [event], *(np.full(k + 1, np.nan) for _ in range(7)),
                                  phase=np.zeros(k + 1, dtype=np.int8))


class CountsSamplesWholeScan(CountsSamples):
    name = "counts_samples_whole"
    whole_scan = True


@pytest.mark.parametrize("cls", [CountsSamples, CountsSamplesWholeScan])
def test_the_harness_asks_whole_scan_and_nothing_else(cls, monkeypatch):
    monkeypatch.setitem(ge.DETECTORS, cls.name, cls)
    streams = ge.RingStreams(cls.name, [GAMMA, GAMMA])
    streams.feed(np.full((2, 30), 5.0), np.full((2, 30), 1e-4))
    ends = streams.end_sweep()
    if cls.whole_scan:
        assert [[(e.index, e.kind) for e in ring] for ring in ends] == [[(29, "corner")]] * 2
    else:  # has an end_scan, but is on-line: reset, no features
        assert ends == [[], []]
    assert all(d.samples_seen == 0 for d in streams.detectors)  # each ring starts afresh either way


def test_whole_scan_is_checked_when_the_class_is_made():
    with pytest.raises(ge.PluginError, match="whole_scan must be True or False; got 'yes'"):
        type("Bad", (ge.Detector,), {"whole_scan": "yes"})
    with pytest.raises(ge.PluginError, match="sets whole_scan = True but has no end_scan"):
        type("NoEnd", (ge.Detector,), {"whole_scan": True})


def test_a_plugin_runs_on_the_base_as_a_built_in_does():
    class Step(ge.Detector):
        name = "step"
        kinds = ("jump",)

        def __init__(self, angle_increment, gate=0.5, range_min=0.0, range_max=math.inf):
            super().__init__(angle_increment, gate, range_min, range_max)

        def reset_track(self):
            self.previous = None

        def step(self, k, r, variance):
            previous, self.previous = self.previous, r
            if previous is not None and abs(r - previous) > self.gate:
                return "jump", ge.Trace(D=abs(r - previous))
            return None

    r = np.r_[np.full(50, 5.0), np.nan, np.full(50, 9.0), np.full(50, 6.0)]
    v = np.full(r.size, 1e-4)
    plugin, builtin = Step(GAMMA).run(r, v), ge.DETECTORS["range_jump"](GAMMA).run(r, v)
    assert [repr(e) for e in plugin.events] == [repr(e) for e in builtin.events]
    assert plugin.indices.tolist() == [101] and not Step.whole_scan


# -- the stream's own checks, messages and kernels (each pins survivors of make mutate) --

def _walls():
    """A wall, a dropout and a far surface: a feature, a gap and a resume."""
    b = np.arange(300) * GAMMA
    r = np.where(b < 1.5, 8.0 / np.cos(b - 0.7), 5.0)
    r[200:203] = np.nan
    return r, np.full(r.size, 1e-6)


def test_validate_config_names_the_parameter_and_keeps_the_limits():
    assert gradedge.stream.validate_config(0.5, "2", 0, 30) == (0.5, 2.0, 0.0, 30.0)
    nearly = math.nextafter(math.pi / 6, 0.0)
    assert gradedge.stream.validate_config(nearly, 1e-300, 0.0, math.inf) == (nearly, 1e-300, 0.0, math.inf)
    for args, message in [
            (("x", 9, 0, 1), "angle_increment must be a number, got 'x'"),
            ((0.01, None, 0, 1), "gate must be a number, got None"),
            ((0.01, 9, [0], 1), "range_min must be a number, got [0]"),
            ((0.01, 9, 0, "far"), "range_max must be a number, got 'far'"),
            ((0.0, 9, 0, 1), "angle_increment must be in (0, π/6) rad, got 0.0"),
            ((math.pi / 6, 9, 0, 1), "angle_increment must be in (0, π/6) rad, got 0.5235987755982988"),
            ((0.01, 0.0, 0, 1), "gate must be a finite number > 0, got 0.0"),
            ((0.01, math.inf, 0, 1), "gate must be a finite number > 0, got inf"),
            ((0.01, math.nan, 0, 1), "gate must be a finite number > 0, got nan"),
            ((0.01, 9, -1e-300, 1), "range_min must be a finite number >= 0, got -1e-300"),
            ((0.01, 9, math.nan, 1), "range_min must be a finite number >= 0, got nan"),
            ((0.01, 9, math.inf, math.inf), "range_min must be a finite number >= 0, got inf"),
            ((0.01, 9, 2.0, 2.0), "range_max must be > range_min (2.0), got 2.0"),
            ((0.01, 9, 0.0, math.nan), "range_max must be > range_min (0.0), got nan")]:
        with pytest.raises(ValueError) as info:
            gradedge.stream.validate_config(*args)
        assert str(info.value) == message


def test_the_base_config_is_the_common_parameters():
    assert CountsSamples(GAMMA, 4.0, 1.0, 30.0).config() == {
        "detector": "counts_samples", "angle_increment": GAMMA, "gate": 4.0, "range_min": 1.0, "range_max": 30.0}


def test_samples_outside_the_valid_values_are_gaps_with_their_range():
    # validity: range_min <= z <= range_max, z < inf, 0 < variance < inf (each bound
    # exactly); an integer beyond the float range is ±inf by its sign, not an error
    det = ge.DETECTORS["range_jump"](GAMMA, range_min=1.0, range_max=20.0)
    samples = [(5.0, 1e-4), (5.0, 0.0), (5.0, 1e-4), (5.0, math.inf), (5.0, 1e-4), (10**400, 1e-4), (5.0, 1e-4),
               (-10**400, 1e-4), (1.0, 1e-4), (20.0, 1e-4), (math.nextafter(20.0, 30.0), 1e-4)]
    events = [det.update(z, v) for z, v in samples]
    assert [(e.kind, e.index, e.range) if e else None for e in events] == [
        None, ("gap", 1, 5.0), ("resume", 2, 5.0), ("gap", 3, 5.0), ("resume", 4, 5.0), ("gap", 5, math.inf),
        ("resume", 6, 5.0), ("gap", 7, -math.inf), ("resume", 8, 1.0), ("jump", 9, 20.0), ("gap", 10, math.nextafter(20.0, 30.0))]
    with pytest.raises(ValueError) as info:
        det.update("near", 1e-4)
    assert str(info.value) == "range and variance must be numbers, got 'near' and 0.0001"


@pytest.mark.parametrize("method", ["feed", "run"])
def test_bad_arrays_are_named(method):
    det = ge.GradientEdgeDetector(GAMMA, kernel="python")
    for args, message in [((np.ones((2, 2)), np.ones(4)), "ranges must be a 1-D array, got shape (2, 2)"),
                          ((np.ones(4), np.ones((4, 1))), "variances must be a 1-D array, got shape (4, 1)"),
                          ((np.ones(4), np.ones(3)), "ranges and variances must have the same length, got 4 and 3")]:
        with pytest.raises(ValueError) as info:
            getattr(det, method)(*args)
        assert str(info.value) == message


def test_a_run_without_features_has_int64_indices_and_int8_phases():
    res = ge.NullDetector(GAMMA).run(np.full(10, 5.0), np.full(10, 1e-4))
    assert res.indices.dtype == np.int64 and res.indices.size == 0 and res.phase.dtype == np.int8


_NULL_SAMPLES = st.sampled_from([math.nan, math.inf, -math.inf, 0.05, 1.0, 2.0, 50.0, 100.0])
_NULL_VARIANCES = st.sampled_from([math.nan, 0.0, 1e-4, math.inf, -1.0, 0.01])


@given(st.lists(st.tuples(_NULL_SAMPLES, _NULL_VARIANCES), max_size=40))
def test_the_vectorised_null_run_is_its_step_by_step_run(samples):
    # NullDetector.run finds the stream's events from where validity changes; the base
    # class's run steps sample by sample: events, traces and the stream's end state agree
    # (every kind of invalid sample, at the start, in runs, at the end; range limits 0.1-60)
    r = np.array([s[0] for s in samples], dtype=np.float64)
    v = np.array([s[1] for s in samples], dtype=np.float64)
    fast, slow = (ge.NullDetector(GAMMA, range_min=0.1, range_max=60.0) for _ in range(2))
    a, b = fast.run(r, v), gradedge.stream.Detector.run(slow, r, v)
    assert repr(a.events) == repr(b.events)  # repr: NaN ranges compare unequal
    for f in ("indices", "D", "lower", "upper", "d_minus", "d_plus", "s_minus", "s_plus", "phase"):
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), f
    assert repr((fast._k, fast._prev_valid, fast._last)) == repr((slow._k, slow._prev_valid, slow._last))
    assert repr(fast.feed(r, v)) == repr(slow.feed(r, v))  # the same state to go on from


def test_a_null_subclass_that_changes_a_step_runs_step_by_step():
    class Fires(ge.NullDetector):
        def _track(self, k, z, var):
            return self._feature(k, z, 1.0), gradedge.stream.NO_GATE

    res = Fires(GAMMA).run(np.full(5, 5.0), np.full(5, 1e-4))
    assert res.indices.tolist() == [0, 1, 2, 3, 4]  # its own _track ran on every sample


@pytest.mark.skipif(not gradedge.stream.KERNEL_BUILT, reason="the compiled kernel is not built")
def test_the_compiled_kernel_runs_feed_and_run_of_plain_lists_as_the_python_one():
    # kernel="c" explicitly: make mutate forces GRADEDGE_KERNEL=python, which only
    # changes what "auto" picks; lists of ints reach the kernel as float64 arrays
    r, v = _walls()
    r_list = [int(x) if math.isfinite(x) and x == 5.0 else x for x in r.tolist()]
    runs = {}
    for kernel in ("c", "python"):
        det = ge.GradientEdgeDetector(GAMMA, kernel=kernel)
        assert det.kernel == kernel
        runs[kernel] = det.run(r_list, v.tolist())
        det.reset()
        runs[kernel + " feed"] = det.feed(r_list[:150], v[:150].tolist()) + det.feed(r_list[150:-1], v[150:-1].tolist())
        runs[kernel + " feed"].append(det.update(r_list[-1], v[-1]))  # the last sample one at a time
    c, py = runs["c"], runs["python"]
    assert runs["c feed"][-1] is runs["python feed"][-1] is None
    assert [repr(e) for e in c.events] == [repr(e) for e in py.events] == [repr(e) for e in runs["python feed"][:-1]] \
        == [repr(e) for e in runs["c feed"][:-1]]
    assert {e.kind for e in c.events} == {"gradient", "gap", "resume"}
    assert c.indices.tolist() == py.indices.tolist() == [150] and c.indices.dtype == np.int64
    for field in ("D", "lower", "upper", "d_minus", "d_plus", "s_minus", "s_plus", "phase"):
        np.testing.assert_array_equal(getattr(c, field), getattr(py, field), err_msg=field)
        assert getattr(c, field).dtype == getattr(py, field).dtype
    empty = ge.GradientEdgeDetector(GAMMA, kernel="c").run(np.full(5, 5.0), np.full(5, 1e-4))
    assert empty.indices.dtype == np.int64 and empty.indices.size == 0
    # a list of Python ints only (numpy would make it an int64 array, which the kernel refuses)
    ints = [repr(e) for e in ge.GradientEdgeDetector(GAMMA, kernel="c").run([5] * 10 + [9] * 10, [1] * 20).events]
    assert ints == [repr(e) for e in ge.GradientEdgeDetector(GAMMA, kernel="python").run([5] * 10 + [9] * 10,
                                                                                          [1] * 20).events]
    det = ge.GradientEdgeDetector(GAMMA, kernel="c")
    assert [repr(e) for e in det.feed([5] * 10 + [9] * 10, [1] * 20)] == ints


class _Overrides(ge.GradientEdgeDetector):
    """A subclass that changes the Python step: the kernel cannot stand in for it."""

    def _reset_track(self):
        super()._reset_track()

    def _track(self, k, z, var):
        return super()._track(k, z, var)


class _Renamed(ge.GradientEdgeDetector):
    """A subclass that changes nothing the kernel ports."""

    name = "renamed"


@pytest.mark.skipif(not gradedge.stream.KERNEL_BUILT, reason="the compiled kernel is not built")
@pytest.mark.parametrize("default", ["c", "python"])
def test_kernel_auto_follows_KERNEL_and_c_refuses_what_it_cannot_run(default, monkeypatch):
    monkeypatch.setattr(gradedge.stream, "KERNEL", default)
    assert ge.GradientEdgeDetector(GAMMA).kernel == default
    assert _Renamed(GAMMA).kernel == default and _Renamed(GAMMA, kernel="c").kernel == "c"
    assert _Overrides(GAMMA).kernel == "python" and _Overrides(GAMMA, kernel="python").kernel == "python"
    for kernel, message in [("c", "kernel='c' cannot run _Overrides: it overrides _reset_track, _track"),
                            ("C", "kernel must be one of ('auto', 'python', 'c'), got 'C'")]:
        with pytest.raises(ValueError) as info:
            _Overrides(GAMMA, kernel=kernel)
        assert str(info.value) == message
    monkeypatch.setattr(gradedge.stream, "_kernel", None)
    with pytest.raises(ValueError) as info:
        ge.GradientEdgeDetector(GAMMA, kernel="c")
    assert str(info.value) == "kernel='c' needs the compiled gradedge._kernel, which is not built"


def test_gap_and_resume_events_carry_both_sides_from_the_first_sample_on():
    det = ge.DETECTORS["range_jump"](GAMMA)
    # an invalid first sample is no gap (there is nothing before it); the next valid
    # one, at index 1, resumes the stream
    events = [det.update(z, 1e-4) for z in (math.nan, 5.0, 5.1, math.inf, 7.0)]
    assert [repr(e) for e in events] == [repr(e) for e in (
        None, ge.Event(1, "resume", None, det.gate, 5.0, None, None, 1, 5.0), None,
        ge.Event(3, "gap", None, det.gate, math.inf, 2, 5.1, None, None),
        ge.Event(4, "resume", None, det.gate, 7.0, None, None, 4, 7.0))]
    det.reset()
    assert det.update(math.nan, 1e-4) is None and det.samples_seen == 1


# -- a plugin's failures and traces, named (docs/plugins.md) ---------------------------

class _Tracer(ge.Detector):
    """A plugin that returns ``self.out`` at sample ``self.at`` (and nothing elsewhere),
    and records the variances it is given."""

    name = "tracer"
    kinds = ("jump",)
    at, out = 5, None

    def reset_track(self):
        self.variances = []

    def step(self, k, r, variance):
        self.variances.append(variance)
        if k == self.at:
            if isinstance(self.out, BaseException):
                raise self.out
            return self.out
        return None


class _Cornerer(_Tracer):
    name = "cornerer"
    kinds = ("corner",)


class _BadReset(_Tracer):
    def reset_track(self):
        raise KeyError("no track")


class _NoProtocol(ge.Detector):
    pass


class _OnlyReset(ge.Detector):
    def reset_track(self):
        pass


def _where(cls):
    return f"detector {cls.name!r} ({cls.__module__}.{cls.__qualname__})"


def _run_plugin(cls, out, at=5, n=8):
    det = cls(GAMMA)
    det.at, det.out = at, out
    return det, det.run(np.full(n, 5.0), np.linspace(1e-4, 8e-4, n))


def test_a_plugin_gets_each_sample_and_its_traces_and_kinds_are_kept():
    det, res = _run_plugin(_Tracer, ("jump", ge.Trace(2.5, 4.0, 6.0, 5.0, 5.0, 0.0, 0.25, 2)))
    assert det.variances == np.linspace(1e-4, 8e-4, 8).tolist()
    assert [repr(e) for e in res.events] == [repr(ge.Event(5, "jump", 2.5, 9.0, 5.0, 4, 5.0, 5, 5.0))]
    assert [res.D[5], res.lower[5], res.upper[5], res.d_minus[5], res.d_plus[5], res.s_minus[5], res.s_plus[5],
            res.phase[5]] == [2.5, 4.0, 6.0, 5.0, 5.0, 0.0, 0.25, 2]
    # a point kind is the sample itself; D = NaN is no statistic; numpy numbers, a
    # start-up phase, equal bounds and +inf above are all valid
    _, res = _run_plugin(_Cornerer, ("corner", ge.Trace(np.float32(0.5), 5.0, 5.0, 5.0, np.inf, phase=np.int64(1))))
    assert [repr(e) for e in res.events] == [repr(ge.Event(5, "corner", 0.5, 9.0, 5.0, 5, 5.0, 5, 5.0))]
    assert res.phase[5] == 1 and res.lower[5] == res.upper[5] == 5.0 and res.d_plus[5] == np.inf
    for trace in (ge.Trace(), None, ge.Trace(math.nan, 1.0, math.inf, phase=2.0)):
        _, res = _run_plugin(_Tracer, ("jump", trace))
        assert res.events[0].D is None and res.phase[5] == (2 if trace and trace.phase else 0)
    assert res.upper[5] == math.inf  # the last: an interval open above
    _, res = _run_plugin(_Tracer, (None, None))
    assert res.events == [] and res.phase.tolist() == [0] * 8


def test_the_base_says_what_a_plugin_must_implement():
    with pytest.raises(ge.PluginError) as info:
        _NoProtocol(GAMMA)
    assert str(info.value) == (f"{_where(_NoProtocol)} failed in reset_track(): NotImplementedError: _NoProtocol "
                               f"must implement reset_track()")
    with pytest.raises(ge.PluginError) as info:
        _OnlyReset(GAMMA).update(5.0, 1e-4)
    assert str(info.value) == (f"{_where(_OnlyReset)} failed in step() at sample 0: NotImplementedError: _OnlyReset "
                               f"must implement step(k, r, variance)")
    with pytest.raises(ge.PluginError) as info:
        _BadReset(GAMMA)
    assert str(info.value) == f"{_where(_BadReset)} failed in reset_track(): KeyError: 'no track'"
    assert _OnlyReset(GAMMA).config() == {"detector": "plugin", "angle_increment": GAMMA, "gate": 9.0,
                                          "range_min": 0.0, "range_max": math.inf}


@pytest.mark.parametrize("out, message", [
    (RuntimeError("boom"), " failed in step() at sample 5: RuntimeError: boom"),
    (SystemExit(3), " failed in step() at sample 5: it called sys.exit(3)"),
    (3.0, ": step() at sample 5 returned 3.0; expected (kind or None, Trace or None)"),
    (("jump", None, None), ": step() at sample 5 returned ('jump', None, None); expected (kind or None, Trace or None)"),
    (ge.Trace(1.0), ": step() at sample 5 returned " + repr(ge.Trace(1.0)) + "; expected (kind or None, Trace or None)"),
    (("jump", 5), ": step() at sample 5 returned the trace 5; expected a gradedge.Trace or None"),
    (("corner", None), ": step() at sample 5 returned the kind 'corner'; expected None or one of its kinds ('jump',)"),
])
def test_a_plugins_failure_is_named_with_the_plugin_and_the_sample(out, message):
    with pytest.raises(ge.PluginError) as info:
        _run_plugin(_Tracer, out)
    assert str(info.value) == _where(_Tracer) + message


def test_a_plugins_feature_at_the_first_sample_of_a_run_is_an_error():
    with pytest.raises(ge.PluginError) as info:
        _run_plugin(_Tracer, ("jump", None), at=0)
    assert str(info.value) == (f"{_where(_Tracer)}: step() reported a 'jump' feature at sample 0, the first sample "
                               f"of a run; a feature needs an earlier valid sample of the same run")


NUMBER = "a number (NaN where it does not exist)"


@pytest.mark.parametrize("fields, field, expected", [
    ({"D": "abc"}, "D", NUMBER), ({"lower": True}, "lower", NUMBER), ({"s_plus": [1.0]}, "s_plus", NUMBER),
    ({"D": 10**400}, "D", "a number a float can hold"),
    ({"D": -1.0}, "D", "NaN or a number >= 0"), ({"D": -math.inf}, "D", "NaN or a number >= 0"),
    ({"s_minus": -1e-9}, "s_minus", "NaN or a number >= 0"), ({"s_plus": -2.0}, "s_plus", "NaN or a number >= 0"),
    ({"lower": math.inf}, "lower", "NaN or a finite range (m)"),
    ({"lower": -math.inf}, "lower", "NaN or a finite range (m)"),
    ({"upper": -math.inf}, "upper", "NaN or a range (m) above -inf"),
    ({"d_minus": -math.inf}, "d_minus", "NaN or a range (m) above -inf"),
    ({"lower": 5.0, "upper": 4.0}, "lower", "at most trace.upper = 4.0"),
    ({"phase": 7}, "phase", "0 (no test), 1 (start-up) or 2 (running)"),
    ({"phase": True}, "phase", "0 (no test), 1 (start-up) or 2 (running)"),
    ({"phase": "2"}, "phase", "0 (no test), 1 (start-up) or 2 (running)"),
])
def test_a_plugins_bad_trace_is_named_with_its_field_and_sample(fields, field, expected):
    trace = ge.Trace(**fields)
    with pytest.raises(ge.PluginError) as info:
        _run_plugin(_Tracer, (None, trace))
    assert str(info.value) == (f"{_where(_Tracer)}: step() at sample 5 returned trace.{field} = "
                               f"{getattr(trace, field)!r}; expected {expected}")


def test_kinds_and_whole_scan_are_checked_when_a_class_is_made_at_run_time():
    # made here, not at import: the check runs in the test (as a plugin's import does)
    kinds = ", ".join(ge.FEATURE_KINDS)
    for bad in (("sobel",), None, "corner"):
        with pytest.raises(ge.PluginError) as info:
            type("Bad", (ge.Detector,), {"__module__": "m", "kinds": bad})
        assert str(info.value) == f"m.Bad.kinds must be a tuple of feature kinds from {kinds}; got {bad!r}"
    made = type("Whole", (ge.Detector,), {"__module__": "m", "whole_scan": True, "end_scan": lambda self: None,
                                          "kinds": ["corner", "line_end"]})
    assert made.whole_scan is True


def test_what_a_result_holds_is_an_attribute():
    # the README's rule: data without arguments is an attribute (a property), what takes
    # an argument a method — the three that were methods once among them
    r, v = _walls()
    res = ge.GradientEdgeDetector(GAMMA).run(r, v)
    assert isinstance(res.features, list) and [e.index for e in res.features] == res.indices.tolist()
    assert all(isinstance(e.near_index, int) for e in res.events)
    assert all(isinstance(type(e).near_index, property) for e in res.events[:1])
    assert isinstance(type(res).features, property) and callable(res.of_kind)


def test_of_kind_refuses_a_kind_that_does_not_exist():
    # a typo used to read as "no such events"
    res = ge.detect(np.linspace(5.0, 6.0, 50), np.full(50, 1e-4), 0.01)
    assert res.of_kind("gradient", "gap") == [e for e in res.events if e.kind in ("gradient", "gap")]
    with pytest.raises(ValueError, match=r"unknown event kind\(s\) 'gradiant'; expected one of gradient, jump"):
        res.of_kind("gradiant")


def test_a_whole_scan_plugin_gives_its_end_scan_features_in_a_whole_scan_run():
    # run() of the stream never called end_scan(): a 2-D run of such a plugin found nothing
    r = np.full(30, 5.0)
    r[10] = np.nan  # a gap and a resume, which stay in the stream's events
    res = CountsSamplesWholeScan(GAMMA).run(r, np.full(30, 1e-4))
    assert [(e.index, e.kind) for e in res.events] == [(10, "gap"), (11, "resume"), (29, "corner")]
    assert res.indices.tolist() == [29]
    assert ge.detect(r, np.full(30, 1e-4), GAMMA, detector=f"{__name__}:CountsSamplesWholeScan").indices.tolist() \
        == [29]

    class Returns(CountsSamplesWholeScan):
        name = "returns_list"

        def end_scan(self):
            return []

    class Outside(CountsSamplesWholeScan):
        name = "outside"

        def end_scan(self):
            k, r = self.last
            return ge.DetectionResult(np.array([99]), [ge.Event(99, "corner", None, self.gate, r, k, r, k, r)],
                                      *(np.full(k + 1, np.nan) for _ in range(7)), phase=np.zeros(k + 1, np.int8))

    with pytest.raises(ge.PluginError, match=r"end_scan\(\) must return a gradedge.DetectionResult, got list"):
        Returns(GAMMA).run(np.full(5, 5.0), np.full(5, 1e-4))
    with pytest.raises(ge.PluginError, match=r"end_scan\(\) reported a 'corner' feature at sample 99"):
        Outside(GAMMA).run(np.full(30, 5.0), np.full(30, 1e-4))
    # the ring streams check them the same way, and start every ring afresh after its end_scan
    import unittest.mock as mock

    with mock.patch.dict(ge.DETECTORS, {"outside": Outside, "returns_list": Returns,
                                        "counts_samples_whole": CountsSamplesWholeScan}):
        for name, words in (("outside", "reported a 'corner' feature at sample 99"),
                            ("returns_list", "must return a gradedge.DetectionResult, got list")):
            streams = ge.RingStreams(name, [GAMMA])
            streams.feed(np.full((1, 30), 5.0), np.full((1, 30), 1e-4))
            with pytest.raises(ge.PluginError, match=words):
                streams.end_sweep()
        streams = ge.RingStreams("counts_samples_whole", [GAMMA])
        for _ in range(2):
            streams.feed(np.full((1, 30), 5.0), np.full((1, 30), 1e-4))
            assert [[(e.index, e.kind) for e in ring] for ring in streams.end_sweep()] == [[(29, "corner")]]
