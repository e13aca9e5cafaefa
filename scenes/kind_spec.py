"""What an object kind is: its typed parameters, what its builder is given and returns.

The kinds themselves (their parameters, builders and triangle estimates) are
:data:`gradedge.scenes.builders.KINDS`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from gradedge.errors import GradedgeError

__all__ = ["REQUIRED", "BuildError", "Param", "BuildContext", "Built", "Kind"]


REQUIRED = object()


class BuildError(GradedgeError):
    """A parameter combination a builder cannot honour; ``key`` names the parameter."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key


@dataclass(frozen=True)
class Param:
    """One builder parameter.

    ``type`` is one of "float", "int", "bool", "points" (a list of [x, y] pairs),
    "file" (a path, relative to the scene file), "scale" (a number or three, each
    > 0); ``lo`` is a lower bound (inclusive unless ``lo_open``); ``hi`` an upper bound.
    """

    type: str
    default: Any = REQUIRED
    lo: float | None = None
    lo_open: bool = False
    hi: float | None = None
    hi_open: bool = False
    doc: str = ""


@dataclass(frozen=True)
class BuildContext:
    """Scene-wide settings a builder needs: ``max_edge`` (m), ``scan_height`` (m).

    ``cache`` holds what an ``estimate`` read so that ``build`` need not read it
    again (a mesh file: ``{path: (V, F)}``); one context serves one scene load.
    """

    max_edge: float
    scan_height: float
    cache: dict = field(default_factory=dict, compare=False, repr=False)


@dataclass
class Built:
    """A builder's output in the local frame.

    vertices (n, 3) float, faces (m, 3) int, truth: list of (x, y, kind, radius),
    info: free-form dict.
    """

    vertices: np.ndarray
    faces: np.ndarray
    truth: list = field(default_factory=list)
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Kind:
    """One object kind: its ``name``, class ``label``, typed ``params`` (name ->
    :class:`Param`), its ``build(params, rng, ctx)`` and ``estimate(params, ctx)`` (an
    upper bound, within about 2x, of the triangles ``build`` makes)."""

    name: str
    label: str
    params: dict
    build: Callable[[dict, np.random.Generator, BuildContext], Built]
    estimate: Callable[[dict, BuildContext], int]
    doc: str = ""
