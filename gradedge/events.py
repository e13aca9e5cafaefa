"""What a detector reports: events as they happen, and per-sample traces of a scan."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["Event", "DetectionResult", "Trace", "EVENT_KINDS", "FEATURE_KINDS", "BREAK_KINDS", "POINT_KINDS",
           "STREAM_KINDS"]

#: What a detector found at a sample, by what its test measures:
#:
#: ``gradient``
#:     a change of spatial gradient broke a predicted gate (the paper's filter, its
#:     unscented variant, the planar filter): a corner or a jump, not told apart.
#: ``jump``
#:     the range jumped between consecutive valid samples (``range_jump``, ``breakpoint``).
#: ``corner``
#:     the surface bends at this sample (``curvature``'s sharp points, the meeting
#:     point of two ``split_merge`` lines).
#: ``line_end``
#:     an extracted line ends here without meeting the next (``split_merge``).
#: ``random``
#:     no test at all: the ``random`` control's draws.
FEATURE_KINDS = ("gradient", "jump", "corner", "line_end", "random")
#: Feature kinds that mark a break between two samples: the event's sides are the
#: last valid sample before it and the sample itself.
BREAK_KINDS = ("gradient", "jump")
#: Feature kinds that mark one sample: both of the event's sides are that sample.
POINT_KINDS = ("corner", "line_end", "random")
#: What the stream itself says, the same for every detector: ``gap``, an invalid
#: sample (REP 117 value, out of limits, bad variance) ended the samples before it;
#: ``resume``, the first valid sample after a run of invalid ones.
STREAM_KINDS = ("gap", "resume")
#: Every kind an :class:`Event` can have.
EVENT_KINDS = FEATURE_KINDS + STREAM_KINDS


_NAN = math.nan


class Trace(NamedTuple):
    """What a detector's test was at one sample: one row of a :class:`DetectionResult`.

    Every field is NaN (``phase`` 0) where the quantity does not exist for the
    detector or the sample; ``Trace()`` is "no test at this sample".

    Attributes
    ----------
    D : float
        The detector's statistic; a feature where it exceeds the gate (for the
        gradient detectors Eq. 11's v²/s, dimensionless; other detectors document
        their own, e.g. a range difference in m).
    lower, upper : float
        The interval of ranges of this sample that would not have been a feature (m).
    d_minus, d_plus : float
        The range(s) the test was centred on: the two predicted bounds of the
        gradient detectors (m); one range twice for detectors with one prediction.
    s_minus, s_plus : float
        Innovation variance of each bound (m²), NaN for detectors without one.
    phase : int
        0 no test, 1 a track's start-up test, 2 the detector's running test.
    """

    D: float = _NAN
    lower: float = _NAN
    upper: float = _NAN
    d_minus: float = _NAN
    d_plus: float = _NAN
    s_minus: float = _NAN
    s_plus: float = _NAN
    phase: int = 0


@dataclass(frozen=True)
class Event:
    """One break in the stream, returned by the ``update`` call that delivered ``index``.

    Attributes
    ----------
    index : int
        Sample index (from the start of the stream) where the event was noted.
    kind : str
        One of :data:`EVENT_KINDS`: a feature kind (:data:`FEATURE_KINDS`) or a
        stream event (``gap``, ``resume``).
    D : float or None
        The detector's statistic at the sample (Eq. 11's v²/s for ``gradient``);
        None for stream events and for features without a statistic.
    gate : float
        The threshold D was compared with.
    range : float
        The range of sample ``index`` as received (may be non-finite for ``gap``).
    last_index, last_range : int or None, float or None
        The last valid sample before the break: the end of the track that ended.
        For a jump seen from its near side this is the occluding edge.  ``None`` when
        there was no valid sample just before (a ``resume``, or the start of a stream).
    next_index, next_range : int or None, float or None
        The first sample after the break, which starts the next track: ``index`` for
        ``gradient`` and ``resume``; ``None`` for ``gap`` (not known on-line yet).
    """

    index: int
    kind: str
    D: float | None
    gate: float
    range: float
    last_index: int | None
    last_range: float | None
    next_index: int | None
    next_range: float | None

    @property
    def strength(self) -> float:
        """How strong a feature this is, for ranking features (larger is stronger): ``D``,
        where the detector has a statistic — the gradient filters' v²/s (how far outside
        the gate), the planar filter's, ``range_jump``'s and ``breakpoint``'s jump,
        ``curvature``'s c, ``split_merge``'s corner angle, ``random``'s uniform draw —
        else NaN: a feature without a strength (a plugin whose ``Trace`` gives no D, a
        ``split_merge`` line end) ranks below every feature with one
        (:mod:`gradedge.experiments.scoring.protocol` says how such features are ordered)."""
        return math.nan if self.D is None else float(self.D)

    @property
    def near_index(self) -> int | None:
        """The sample on the nearer (occluding) side of the break, if both sides are known.

        For a ``gap`` or ``resume`` the only valid side is returned: against open sky
        the valid side is the occluding one.
        """
        if self.last_index is None:
            return self.next_index
        if self.next_index is None:
            return self.last_index
        return self.last_index if self.last_range <= self.next_range else self.next_index


@dataclass(frozen=True, eq=False)
class DetectionResult:
    """A detector run over one scan.

    All per-sample arrays have shape (n,) and are NaN where the quantity did not
    exist for that sample (invalid samples, samples used to start a track).

    Attributes
    ----------
    indices : (m,) int
        Samples where a feature (any of :data:`FEATURE_KINDS`) was noted, increasing.
    events : list of Event
        Every event, in stream order.
    D : (n,) float
        Eq. 11 value of each gated sample.
    lower, upper : (n,) float
        The gate actually applied: lower bound − 3√s of that bound, upper bound + 3√s
        of that bound (m); ``±inf`` where a bound was singular (footnote 4) and the
        sensor limit is infinite.
    d_minus, d_plus : (n,) float
        Predicted bounds C x̂⁻(k+1|k), C x̂⁺(k+1|k) (Eqs. 2, 3), after footnote 4.
    s_minus, s_plus : (n,) float
        Eq. 10 innovation variance of each bound (m²).
    phase : (n,) int8
        0 where no gate existed, 1 where a new track's third sample was checked
        against the Eq. 1 plane through the first two, 2 where the gradient gate of a
        running track was applied.
    """

    indices: np.ndarray
    events: list
    D: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    d_minus: np.ndarray
    d_plus: np.ndarray
    s_minus: np.ndarray
    s_plus: np.ndarray
    phase: np.ndarray

    def of_kind(self, *kinds: str) -> list:
        """The events whose kind is one of ``kinds`` (each one of :data:`EVENT_KINDS`: a
        misspelt kind is a ``ValueError``, not an empty list that reads as "none found")."""
        unknown = [k for k in kinds if k not in EVENT_KINDS]
        if unknown:
            raise ValueError(f"unknown event kind(s) {', '.join(map(repr, unknown))}; expected one of "
                             f"{', '.join(EVENT_KINDS)}")
        return [e for e in self.events if e.kind in kinds]

    @property
    def features(self) -> list:
        """The feature events (every kind but ``gap`` and ``resume``), in stream order."""
        return [e for e in self.events if e.kind not in STREAM_KINDS]
