"""What a detector's class takes, asked of the registry once per class.

:class:`gradedge.experiments.config.DetectorConfig` asks whether its detector takes a
keyword (``seed``, ``update``) for every scan of a run; :func:`parameters` answers from
the class's signature, read once.
"""

from __future__ import annotations

import functools

from gradedge.errors import GradedgeError

__all__ = ["parameters", "takes_update", "no_update_rule"]


@functools.lru_cache(maxsize=256)
def _signature_names(factory) -> frozenset:
    import inspect

    return frozenset(inspect.signature(factory).parameters)


def parameters(factory) -> frozenset:
    """The keyword names of ``factory``'s signature, read once per factory (every scan of
    a run asks whether its detector takes a ``seed``: ``inspect.signature`` costs ~15 µs a
    call against ~1.5 µs for the whole question answered from here); an unhashable
    factory (a callable instance) is asked afresh.  ``inspect.signature``'s errors pass."""
    try:
        return _signature_names(factory)
    except TypeError:
        return _signature_names.__wrapped__(factory)


def takes_update(name) -> bool | None:
    """Whether detector ``name`` has the EKF update rule (``update=``); None for what names
    no detector (the config names it as unknown) or one without a signature."""
    from gradedge import resolve_detector

    if not isinstance(name, str):
        return None
    try:
        return "update" in parameters(resolve_detector(name).factory)
    except (GradedgeError, TypeError, ValueError):
        return None


def no_update_rule(name: str) -> str:
    """Why ``update`` does nothing for detector ``name``: the detectors that have the rule."""
    import gradedge

    family = [n for n in gradedge.DETECTORS if takes_update(n)]
    return f"detector {name!r} has no update rule; update applies to {', '.join(family)}"
