"""Control detectors: the harness's own sanity checks for any score.

A score measures a detector only if a detector that detects nothing gets no credit
from it and one that fires at random gets what chance gives.  Two detectors behind
the common interface of :class:`gradedge.Detector` make those
controls runnable wherever a detector is (``gradedge.DETECTORS``, configs, the CLI):

``null`` (:class:`NullDetector`)
    Never fires.  It reports only what the stream itself says: the ``gap`` and
    ``resume`` events at invalid samples (REP 117), which every stream detector
    reports the same way.  The features an evaluation places from these events
    (edges against open sky) are *free*: they come without any detection.
``random`` (:class:`RandomDetector`)
    Fires at each valid sample with probability ``rate``, independently, from a
    seeded generator; plus the same ``gap``/``resume`` events.

Both are on-line, chunk-invariant and never raise on bad samples, like every
detector here.  Their traces are empty (``phase`` 0, NaN elsewhere).
"""

from __future__ import annotations

import math

import numpy as np

from gradedge.arrays import real_array
from gradedge.events import DetectionResult, Event
from gradedge.stream import NO_GATE, Detector

__all__ = ["NullDetector", "RandomDetector"]


class NullDetector(Detector):
    """A detector that never fires: only the stream's own ``gap``/``resume`` events.

    Parameters
    ----------
    angle_increment : float
        γ (rad), in (0, π/6), checked as for every detector.
    gate : None
        Unused (accepted so that configs and the CLI treat it like any detector).
    range_min, range_max : float
        Sensor limits (m): samples outside are invalid and give ``gap``/``resume``.
    """

    name = "null"
    kinds = ()

    def __init__(self, angle_increment, gate=None, range_min=0.0, range_max=math.inf):
        super().__init__(angle_increment, 1.0 if gate is None else gate, range_min, range_max)
        self.gate = None if gate is None else self.gate  # the base's checked float, not the argument

    def _reset_track(self):
        pass

    def _track(self, k, z, var):
        return None, NO_GATE

    def run(self, ranges, variances) -> DetectionResult:
        """:meth:`Detector.run`, vectorised: the stream's events are where validity
        changes, so no sample needs the per-sample step (a scan of a million samples
        costs milliseconds).  The same result and end state as the step-by-step run,
        which a subclass that changes a step still gets."""
        cls = type(self)
        if cls._step is not Detector._step or cls._track is not NullDetector._track \
                or cls._reset_track is not NullDetector._reset_track:
            return super().run(ranges, variances)
        ranges, variances = real_array("ranges", ranges), real_array("variances", variances)
        if ranges.ndim != 1 or variances.ndim != 1 or ranges.shape != variances.shape:
            return super().run(ranges, variances)  # its error names the argument
        self.reset()
        n = ranges.size
        with np.errstate(invalid="ignore"):  # NaN fails every comparison: invalid, as _step has it
            valid = (self.range_min <= ranges) & (ranges <= self.range_max) & (ranges < math.inf) \
                & (0.0 < variances) & (variances < math.inf)
        before = np.concatenate([[False], valid[:-1]])  # the stream starts with no valid sample
        z = ranges.tolist()
        events = []
        for k in np.flatnonzero(valid != before).tolist():
            if valid[k]:  # a resume (never at sample 0: no stream before it)
                if k > 0:
                    events.append(Event(k, "resume", None, self.gate, z[k], None, None, k, z[k]))
            else:  # a gap, after the valid sample k - 1
                events.append(Event(k, "gap", None, self.gate, z[k], k - 1, z[k - 1], None, None))
        self._k = n
        if n:
            self._prev_valid = bool(valid[-1])
            last = np.flatnonzero(valid)
            if last.size:
                self._last = (int(last[-1]), z[int(last[-1])])
        nan = np.full(n, np.nan)
        return DetectionResult(np.zeros(0, dtype=np.int64), events, *(nan.copy() for _ in range(7)),
                               phase=np.zeros(n, dtype=np.int8))


class RandomDetector(Detector):
    """Fires at uniformly random valid samples, at ``rate`` per valid sample.

    Parameters
    ----------
    angle_increment : float
        γ (rad), in (0, π/6).
    gate : None
        Unused.
    range_min, range_max : float
        Sensor limits (m).
    rate : float
        Probability in [0, 1] that a valid sample is a feature.  Default 0.02
        (about the gradient detector's density on the shipped scenes: 30 features
        in ~1440 samples).
    seed : int or sequence of int
        Seeds ``numpy.random.default_rng``; :meth:`reset` restarts the same
        sequence, so a scan run twice gives the same features.  The evaluation
        harness seeds it from the run's seed and the scan's index.

    One uniform draw is taken per *valid* sample, in stream order, so any chunking
    of a stream gives the same events.  The first sample after an invalid one (or
    of the stream) never fires: it carries the ``resume`` event.  A feature is an event of kind
    ``"random"`` whose ``D`` is a uniform number in [0, 1), its strength for ranking
    (it has no test statistic), drawn from a stream of its own (spawned from ``seed``)
    so that the strengths never change which samples fire; both of its sides are the
    sample itself.
    """

    name = "random"
    kinds = ("random",)

    def __init__(self, angle_increment, gate=None, range_min=0.0, range_max=math.inf, rate=0.02, seed=0):
        try:
            rate_f = float(rate)
        except (TypeError, ValueError):
            raise ValueError(f"rate must be a number in [0, 1], got {rate!r}") from None
        if isinstance(rate, bool) or not 0.0 <= rate_f <= 1.0:
            raise ValueError(f"rate must be a number in [0, 1], got {rate!r}")
        try:
            np.random.SeedSequence(seed)
        except (TypeError, ValueError):
            raise ValueError(f"seed must be a non-negative integer or a sequence of them, got {seed!r}") from None
        self.rate = rate_f
        self.seed = seed
        super().__init__(angle_increment, 1.0 if gate is None else gate, range_min, range_max)
        self.gate = None if gate is None else self.gate  # the base's checked float, not the argument

    def config(self) -> dict:
        return {**super().config(), "rate": self.rate, "seed": self.seed}

    def reset(self) -> None:
        seeds = np.random.SeedSequence(self.seed)
        self._rng = np.random.default_rng(seeds)
        self._strengths = np.random.default_rng(seeds.spawn(1)[0])
        super().reset()

    def _reset_track(self):
        pass

    def _track(self, k, z, var):
        # One draw per valid sample, fired or not, so chunking never shifts the sequence.
        # The first sample of a track (a resume) cannot fire: it has its own event, and
        # no detector here can judge a sample without the one before it.
        fire = self._rng.random() < self.rate
        if fire and self._prev_valid:
            return self._feature(k, z, float(self._strengths.random())), NO_GATE
        return None, NO_GATE

    def _feature(self, k, z, D, kind="random"):
        return Event(k, kind, D, self.gate, z, k, z, k, z)
