"""Detectors of one's own: the public base class and the registry that finds them.

A detector of one's own subclasses :class:`Detector` and implements two methods;
the base class does the rest of the stream (sample index, validity, ``gap`` and
``resume`` events, chunks, whole-scan traces), exactly as for the built-in
detectors:

``reset_track(self) -> None``
    Forget the current track.  Called at the start of every stream (from
    ``__init__`` and ``reset``) and after every invalid sample, so ``step`` only ever
    sees runs of consecutive valid samples.  ``__init__`` calls it: set the
    parameters it needs before calling ``super().__init__``.
``step(self, k, r, variance) -> (kind, trace)``
    One valid sample: index ``k`` (int, from the start of the stream), range ``r``
    (m, finite, within ``[range_min, range_max]``) and its variance (m², finite,
    > 0).  The first sample of each run only starts a track: it carries the run's
    ``resume`` event, and a feature reported there is an error.  Returns a pair:
    ``kind`` is None (no feature at this sample) or one of the class's
    :attr:`Detector.kinds`; ``trace`` is a :class:`~gradedge.events.Trace` of the
    test at this sample, or None where no test was made.  A bare ``None`` means
    ``(None, None)``.  The feature's ``Event.D`` is ``trace.D`` (None where there is
    no trace or it is NaN); a break kind (``gradient``, ``jump``) spans from the last
    valid sample to ``k``, a point kind (``corner``, ``line_end``, ``random``) is
    sample ``k`` alone (:data:`~gradedge.events.BREAK_KINDS`,
    :data:`~gradedge.events.POINT_KINDS`).

The constructor takes ``(angle_increment, gate=<default>, range_min=0.0,
range_max=inf, **params)``, all keywords with defaults except ``angle_increment``
(rad): the harness passes the scan's increment and limits, and a config's
``[detector]`` table the rest (``[detector.params]`` any other keyword).  ``gate``
must be a finite number > 0 (the threshold on the detector's own statistic).  A
factory function with the same signature that returns a :class:`Detector` (or any
built-in detector) may stand in for a class.

Registration, by name (:func:`resolve_detector`, used by every command and config):

1. a built-in name (:data:`gradedge.DETECTORS`);
2. ``"module:Class"`` or ``"module:factory"`` (dots allowed on both sides): the module
   is imported when the name is first resolved, so it must be importable (on
   ``sys.path``, or installed);
3. an entry point of the group ``gradedge.detectors`` of an installed distribution,
   ``name = "module:Class"`` in its ``[project.entry-points."gradedge.detectors"]``
   table, loaded only when that name is asked for.

A name that is none of these raises :class:`UnknownDetectorError` listing the known
names; a plugin that cannot be loaded, is of the wrong type, fails in ``step`` or
returns what the protocol does not allow raises :class:`PluginError` naming it and
its origin (the class, and the sample index for ``step``).  Both are
:class:`~gradedge.errors.GradedgeError`.
"""

from __future__ import annotations

import importlib
import inspect
import math
import sys
from dataclasses import dataclass
from typing import Callable

from gradedge.detector import NO_GATE, StreamDetector
from gradedge.errors import GradedgeError
from gradedge.events import BREAK_KINDS, FEATURE_KINDS, Event, Trace

__all__ = ["Detector", "DetectorSpec", "PluginError", "UnknownDetectorError", "ENTRY_POINT_GROUP",
           "resolve_detector", "available_detectors"]

#: The entry-point group plugins register their detectors in.
ENTRY_POINT_GROUP = "gradedge.detectors"


class PluginError(GradedgeError):
    """A detector plugin that cannot be loaded, is of the wrong type, or fails while running."""


class UnknownDetectorError(GradedgeError):
    """A detector name that is neither built in, nor ``module:Class``, nor an installed plugin."""


class Detector(StreamDetector):
    """Base class of a stream detector of one's own (see the module docstring).

    Class attributes a subclass sets:

    name : str
        Its name in saved configs (``config()["detector"]``).
    kinds : tuple of str
        The feature kinds it reports, from :data:`~gradedge.events.FEATURE_KINDS`
        (default ``("gradient",)``; ``()`` for a detector that never fires).

    It inherits ``update(r, variance) -> Event | None`` (one sample), ``feed(ranges,
    variances) -> list[Event]`` (a chunk), ``run(ranges, variances) ->
    DetectionResult`` (a whole scan from a fresh stream, with traces), ``reset()`` and
    ``config()`` (override it to add parameters, ``{**super().config(), ...}``).
    """

    name = "plugin"

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        kinds = cls.kinds
        bad = [k for k in kinds if k not in FEATURE_KINDS] if isinstance(kinds, (tuple, list)) else [kinds]
        if bad:
            raise PluginError(f"{cls.__module__}.{cls.__qualname__}.kinds must be a tuple of feature kinds from "
                              f"{', '.join(FEATURE_KINDS)}; got {cls.kinds!r}")

    def reset_track(self) -> None:
        """Forget the current track (start of a stream, after an invalid sample)."""
        raise NotImplementedError(f"{type(self).__qualname__} must implement reset_track()")

    def step(self, k: int, r: float, variance: float):
        """Test one valid sample; return ``(kind or None, Trace or None)``."""
        raise NotImplementedError(f"{type(self).__qualname__} must implement step(k, r, variance)")

    def _where(self) -> str:
        return f"detector {self.name!r} ({type(self).__module__}.{type(self).__qualname__})"

    def _reset_track(self):
        try:
            self.reset_track()
        except GradedgeError:
            raise
        except Exception as exc:
            raise PluginError(f"{self._where()} failed in reset_track(): {type(exc).__name__}: {exc}") from exc

    def _track(self, k, z, var):
        try:
            out = self.step(k, z, var)
        except GradedgeError:
            raise
        except Exception as exc:
            raise PluginError(f"{self._where()} failed in step() at sample {k}: {type(exc).__name__}: {exc}") from exc
        if out is None:
            return None, NO_GATE
        if not (isinstance(out, tuple) and len(out) == 2 and not isinstance(out, Trace)):
            raise PluginError(f"{self._where()}: step() at sample {k} returned {out!r}; expected "
                              f"(kind or None, Trace or None)")
        kind, trace = out
        if trace is None:
            trace = NO_GATE
        elif not isinstance(trace, Trace):
            raise PluginError(f"{self._where()}: step() at sample {k} returned the trace {trace!r}; expected a "
                              f"gradedge.Trace or None")
        if kind is None:
            return None, trace
        if kind not in self.kinds:
            raise PluginError(f"{self._where()}: step() at sample {k} returned the kind {kind!r}; expected None or "
                              f"one of its kinds {self.kinds!r}")
        if not self._prev_valid:
            # as for every built-in: the first sample of a run carries its resume event,
            # and there is no earlier sample of the run to tell a break from
            raise PluginError(f"{self._where()}: step() reported a {kind!r} feature at sample {k}, the first "
                              f"sample of a run; a feature needs an earlier valid sample of the same run")
        try:
            D = float(trace.D)
        except (TypeError, ValueError):
            raise PluginError(f"{self._where()}: step() at sample {k} returned trace.D = {trace.D!r}; expected a "
                              f"number") from None
        D = None if math.isnan(D) else D
        if kind in BREAK_KINDS:
            return self._feature(k, z, D, kind), trace
        return Event(k, kind, D, self.gate, z, k, z, k, z), trace


@dataclass(frozen=True)
class DetectorSpec:
    """What a detector name resolved to.

    Attributes
    ----------
    name : str
        The name as asked for.
    factory : callable
        A detector class, or a function ``(angle_increment, **config) -> detector``.
    origin : str
        ``"built-in"``, ``"module:attr"`` for a named module, or ``"plugin X from
        distribution Y (module:attr)"`` for an entry point.
    """

    name: str
    factory: Callable
    origin: str

    @property
    def kinds(self) -> tuple:
        """The feature kinds the detector declares (a factory's: unknown, ``()``)."""
        return tuple(getattr(self.factory, "kinds", ()) or ())

    def summary(self) -> str:
        """The first line of its docstring."""
        doc = (inspect.getdoc(self.factory) or "").strip().splitlines()
        return doc[0] if doc else ""

    def make(self, angle_increment, **config):
        """A fresh detector; a factory that returns something else is a :class:`PluginError`."""
        try:
            det = self.factory(angle_increment, **config)
        except TypeError as exc:
            raise GradedgeError(f"bad parameters for detector {self.name!r}: {exc}") from None
        except ValueError:
            raise  # the detector's own check of a parameter, which names it
        except Exception as exc:
            if self.origin == "built-in":
                raise
            raise PluginError(f"detector {self.name!r} ({self.origin}) failed to construct: "
                              f"{type(exc).__name__}: {exc}") from exc
        if not isinstance(det, StreamDetector):
            raise PluginError(f"detector {self.name!r} ({self.origin}) made a {type(det).__name__}; expected a "
                              f"gradedge.Detector")
        return det


_ENTRY_POINTS: dict = {}


def _entry_points():
    """The entry points of :data:`ENTRY_POINT_GROUP`, not loaded.

    Read once per ``sys.path``: scanning every installed distribution takes tens of
    milliseconds, and the harness resolves a name once per scan.  A distribution
    installed while the process runs is seen once ``sys.path`` changes.
    """
    key = tuple(sys.path)
    eps = _ENTRY_POINTS.get(key)
    if eps is None:
        import importlib.metadata  # here: its import (email, zipfile: 25 ms) only when plugins are looked up

        eps = _ENTRY_POINTS[key] = list(importlib.metadata.entry_points(group=ENTRY_POINT_GROUP))
    return eps


def _dist_name(ep) -> str:
    dist = getattr(ep, "dist", None)
    return dist.name if dist is not None else "?"


def _check_factory(name, obj, origin):
    if isinstance(obj, type):
        if not issubclass(obj, StreamDetector):
            raise PluginError(f"detector {name!r} ({origin}) is the class {obj.__module__}.{obj.__qualname__}, "
                              f"which is not a subclass of gradedge.Detector")
    elif not callable(obj):
        raise PluginError(f"detector {name!r} ({origin}) is a {type(obj).__name__}; expected a subclass of "
                          f"gradedge.Detector or a factory function returning one")
    return DetectorSpec(name, obj, origin)


def _from_module(name: str) -> DetectorSpec:
    module_name, _, attr = name.partition(":")
    if not module_name or not attr:
        raise UnknownDetectorError(f"detector {name!r}: expected module:Class, e.g. mypackage.detectors:MyDetector")
    try:
        obj = importlib.import_module(module_name)
    except Exception as exc:
        raise PluginError(f"detector {name!r}: module {module_name!r} failed to import: "
                          f"{type(exc).__name__}: {exc}") from exc
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise PluginError(f"detector {name!r}: module {module_name!r} has no attribute {attr!r}") from None
    return _check_factory(name, obj, name)


def _from_entry_point(ep) -> DetectorSpec:
    origin = f"plugin {ep.name!r} from distribution {_dist_name(ep)!r} ({ep.value})"
    try:
        obj = ep.load()
    except Exception as exc:
        raise PluginError(f"plugin {ep.name!r} from distribution {_dist_name(ep)!r} failed to load: "
                          f"{type(exc).__name__}: {exc}") from exc
    return _check_factory(ep.name, obj, origin)


def _builtins() -> dict:
    from gradedge.api import DETECTORS

    return DETECTORS


def resolve_detector(name: str) -> DetectorSpec:
    """The detector a config or flag names (see the module docstring for the order).

    Raises :class:`UnknownDetectorError` (listing the known names) or
    :class:`PluginError`.
    """
    if not isinstance(name, str) or not name:
        raise UnknownDetectorError(f"a detector name must be a non-empty string, got {name!r}")
    builtins = _builtins()
    if name in builtins:
        return _check_factory(name, builtins[name], "built-in")
    if ":" in name:
        return _from_module(name)
    matches = [ep for ep in _entry_points() if ep.name == name]
    if len({(ep.value, _dist_name(ep)) for ep in matches}) > 1:
        raise PluginError(f"detector {name!r} is registered by more than one plugin: "
                          + ", ".join(f"{ep.value} from distribution {_dist_name(ep)!r}" for ep in matches))
    if matches:
        return _from_entry_point(matches[0])
    known = sorted(set(builtins) | {ep.name for ep in _entry_points()})
    raise UnknownDetectorError(f"unknown detector {name!r}; known detectors: {', '.join(known)} "
                               f"(or module:Class for a detector of one's own)")


def available_detectors() -> list[tuple[str, str]]:
    """Every detector name with its origin, without loading any plugin: the built-ins,
    then the installed plugins by name; ``(name, origin)`` pairs.  A plugin whose name
    a built-in already has is listed as shadowed (the built-in wins)."""
    builtins = _builtins()
    out = [(name, "built-in") for name in sorted(builtins)]
    for ep in sorted(_entry_points(), key=lambda e: (e.name, _dist_name(e))):
        origin = f"plugin from distribution {_dist_name(ep)} ({ep.value})"
        out.append((ep.name, origin + (", shadowed by the built-in" if ep.name in builtins else "")))
    return out
