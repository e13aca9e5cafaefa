"""Detectors of one's own: the registry that finds every detector by name.

A detector of one's own subclasses :class:`gradedge.Detector` (defined in
:mod:`gradedge.stream`, the base class of the built-in detectors too, which says the
protocol: ``reset_track()`` and ``step(k, r, variance) -> (kind, trace)``, the class
attributes ``name`` and ``kinds``, and the constructor ``(angle_increment,
gate=<default>, range_min=0.0, range_max=inf, **params)``).  A factory function with
the same signature that returns a :class:`~gradedge.Detector` may stand in for a
class.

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
import sys
from dataclasses import dataclass
from typing import Callable

from gradedge.errors import GradedgeError, PluginError, UnknownDetectorError
from gradedge.stream import Detector, plugin_failure

__all__ = ["Detector", "DetectorSpec", "PluginError", "UnknownDetectorError", "ENTRY_POINT_GROUP",
           "resolve_detector", "available_detectors"]

#: The entry-point group plugins register their detectors in.
ENTRY_POINT_GROUP = "gradedge.detectors"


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
        """Its docstring's first paragraph, on one line (a summary may wrap: cut at its first
        line, it once ended mid-sentence)."""
        return " ".join((inspect.getdoc(self.factory) or "").strip().split("\n\n")[0].split())

    def make(self, angle_increment, **config):
        """A fresh detector; a factory that returns something else is a :class:`PluginError`."""
        try:
            det = self.factory(angle_increment, **config)
        except TypeError as exc:
            raise GradedgeError(f"bad parameters for detector {self.name!r}: {exc}") from None
        except GradedgeError:
            raise  # names what it refused already (a plugin that makes another, a PluginError of its own)
        except ValueError as exc:  # the detector's own check of a parameter
            if self.origin == "built-in":
                raise  # which names it
            where = "" if self.origin == self.name else f" ({self.origin})"
            raise PluginError(f"detector {self.name!r}{where} refused its parameters: {exc}") from exc
        except (Exception, SystemExit) as exc:  # a plugin's sys.exit() is its failure, not the program's exit
            if self.origin == "built-in":
                raise
            raise PluginError(f"detector {self.name!r} ({self.origin}) failed to construct: "
                              f"{plugin_failure(exc)}") from exc
        if not isinstance(det, Detector):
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
        if not issubclass(obj, Detector):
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
    except (Exception, SystemExit) as exc:  # a sys.exit(0) at import once ended the program with 0 and no output
        raise PluginError(f"detector {name!r}: module {module_name!r} failed to import: "
                          f"{plugin_failure(exc)}") from exc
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
    except (Exception, SystemExit) as exc:
        raise PluginError(f"plugin {ep.name!r} from distribution {_dist_name(ep)!r} failed to load: "
                          f"{plugin_failure(exc)}") from exc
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
