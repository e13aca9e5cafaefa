"""What a detector reports: events as they happen, and per-sample traces of a scan."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Event", "DetectionResult", "EVENT_KINDS"]

#: ``gradient``: a valid sample fell outside the gate (D > gate) and started a new track.
#: ``gap``: an invalid sample (REP 117 value, out of limits, bad variance) ended the
#: samples before it.  ``resume``: the first valid sample after a run of invalid ones.
EVENT_KINDS = ("gradient", "gap", "resume")


@dataclass(frozen=True)
class Event:
    """One break in the stream, returned by the ``update`` call that delivered ``index``.

    Attributes
    ----------
    index : int
        Sample index (from the start of the stream) where the event was noted.
    kind : str
        One of :data:`EVENT_KINDS`.
    D : float or None
        Eq. 11 value v²/s of the sample (``gradient`` only, else None).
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
        Samples where a ``gradient`` feature was noted, increasing.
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
        """The events whose kind is one of ``kinds``."""
        return [e for e in self.events if e.kind in kinds]
