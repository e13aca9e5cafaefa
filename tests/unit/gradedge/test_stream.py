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
