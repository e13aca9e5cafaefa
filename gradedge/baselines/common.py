"""What the baselines share: parameter checks, the saturation of ``D``, and
:class:`ScanDetector`, the stream interface of the whole-scan baselines.

Whole-scan baselines (:class:`ScanDetector`, ``whole_scan = True``) buffer the stream:
``update`` and ``feed`` return the ``gap``/``resume`` events at once, as the core
does, and :meth:`ScanDetector.end_scan` runs the detector over the buffered scan,
returns its :class:`~gradedge.events.DetectionResult` and starts the next scan.
``run`` is ``reset`` + ``feed`` + ``end_scan``.  Their feature events describe a
point, not a break between two samples: ``last_index = next_index = index``.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from gradedge.events import FEATURE_KINDS, DetectionResult, Event
from gradedge.stream import NO_GATE, Detector

__all__ = ["check_number", "check_integer", "finite_or_big", "BIG", "ScanDetector"]

#: The largest float: where a statistic ``D`` saturates.
BIG = sys.float_info.max


def check_number(name, value, *, low=None, high=None, low_open=True, high_open=True, finite=True):
    """``value`` as a float inside the given interval, else ``ValueError`` naming it."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    ok = not math.isnan(x) and (math.isfinite(x) or not finite)
    if ok and low is not None:
        ok = x > low if low_open else x >= low
    if ok and high is not None:
        ok = x < high if high_open else x <= high
    if not ok:
        lo = "" if low is None else f"{'(' if low_open else '['}{low:g}"
        hi = "" if high is None else f"{high:g}{')' if high_open else ']'}"
        where = f" in {lo or '(-inf'}, {hi or 'inf)'}" if (lo or hi) else ""
        raise ValueError(f"{name} must be a {'finite ' if finite else ''}number{where}, got {value!r}")
    return x


def check_integer(name, value, low):
    """``value`` as an int ``>= low`` (not a bool), else ``ValueError`` naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def finite_or_big(D):
    """``D`` saturated at the largest float, so that an event's ``D`` stays finite."""
    return D if D < BIG else BIG  # NaN never reaches here; inf saturates


class ScanDetector(Detector):
    """A whole-scan detector behind the stream interface.

    ``update``/``feed`` buffer the samples and return the ``gap``/``resume`` events
    at once (validity is known on-line); the features need the whole scan and come
    from :meth:`end_scan`, which also starts the next scan.  Subclasses implement
    ``_detect(ranges, variances, valid) -> (features, D_trace)`` where ``features``
    is a list of ``(index, D or None)`` (of the kind ``kinds[0]``) or ``(index, D or
    None, kind)``, at most one per index.
    """

    name = "scan"
    whole_scan = True

    def reset(self) -> None:
        self._samples = []  # (k, r, σ_r²) of the valid samples of this scan
        self._events = []   # gap/resume events of this scan
        super().reset()

    def _reset_track(self):
        pass  # a gap ends nothing here; the buffer is the scan's

    def _track(self, k, z, var):
        self._samples.append((k, z, var))
        return None, NO_GATE

    def _step(self, z, var):
        event, trace = super()._step(z, var)
        if event is not None:
            self._events.append(event)
        return event, trace

    def end_scan(self) -> DetectionResult:
        """Detect features in the samples since the last ``reset``/``end_scan``.

        Indices count from the first sample of this scan.  The detector is then
        reset: the next sample is index 0 of the next scan.
        """
        n = self._k
        ranges = np.full(n, np.nan)
        variances = np.full(n, np.nan)
        valid = np.zeros(n, dtype=bool)
        if self._samples:
            k, z, var = (np.array(c) for c in zip(*self._samples))
            k = k.astype(np.int64)
            ranges[k], variances[k], valid[k] = z, var, True
        with np.errstate(all="ignore"):
            features, D_trace = self._detect(ranges, variances, valid)
        features = sorted((f if len(f) == 3 else (*f, self.kinds[0]) for f in features), key=lambda f: f[0])
        feature_events = [Event(int(i), kind, None if D is None else float(finite_or_big(D)), self.gate,
                                float(ranges[i]), int(i), float(ranges[i]), int(i), float(ranges[i]))
                          for i, D, kind in features]
        # stream order; at one index a resume comes before the feature it starts
        events = sorted(self._events + feature_events, key=lambda e: (e.index, e.kind in FEATURE_KINDS))
        nan = np.full(n, np.nan)
        result = DetectionResult(np.array([f[0] for f in features], dtype=np.int64), events,
                                 np.asarray(D_trace, dtype=np.float64), nan.copy(), nan.copy(), nan.copy(),
                                 nan.copy(), nan.copy(), nan.copy(), phase=np.zeros(n, dtype=np.int8))
        self.reset()
        return result

    def run(self, ranges, variances) -> DetectionResult:
        """Detect features in one whole scan, from a fresh stream."""
        self.reset()
        self.feed(ranges, variances)  # validates the arrays like the core's run
        return self.end_scan()

    def _detect(self, ranges, variances, valid):  # pragma: no cover - abstract
        raise NotImplementedError
