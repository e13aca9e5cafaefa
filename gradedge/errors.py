"""The one base class of the errors a user can cause and fix, and its kinds.

:class:`GradedgeError` is a ``ValueError``, so code that catches ``ValueError`` still
catches it.  Every error the package raises for bad input — a config key, a scene
file, a pose inside an object, a log line, an unwritable results folder — derives
from it and carries a message that names the thing and what was expected.  The CLI
prints such an error as one line and exits 2; any other exception is a bug, printed
as one line too (with the traceback under ``gradedge -v``).

:class:`PluginError` and :class:`UnknownDetectorError` are the detector registry's
(:mod:`gradedge.plugin`); they live here because the base class of every detector
(:mod:`gradedge.stream`) raises the first too.
"""

__all__ = ["GradedgeError", "PluginError", "UnknownDetectorError"]


class GradedgeError(ValueError):
    """An input the user can fix; the message names it and what was expected."""


class PluginError(GradedgeError):
    """A detector plugin that cannot be loaded, is of the wrong type, or fails while running."""


class UnknownDetectorError(GradedgeError):
    """A detector name that is neither built in, nor ``module:Class``, nor an installed plugin."""
