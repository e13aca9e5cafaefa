"""Arrays of real numbers from what a caller passes: the one check every entry point makes.

``np.asarray(x, dtype=float)`` takes more than numbers: booleans (``True`` is 1 m),
strings (``"5.0"`` is 5 m), dates (days since 1970), and complex values with a
warning that drops their imaginary part.  A range stream given any of these is a
caller's mistake, and read as numbers it would be a silent wrong answer; so they are
refused here with the name of the argument and what it held.  NaN and ±inf stay
numbers: they are invalid *samples* (REP 117), which the detectors handle.
"""

from __future__ import annotations

import numbers

import numpy as np

from gradedge.errors import GradedgeError

__all__ = ["real_array", "check_real"]

#: numpy dtype kinds that are real numbers: signed and unsigned integers, floats.
REAL_KINDS = "iuf"


def real_array(name: str, value, dtype=np.float64) -> np.ndarray:
    """``value`` as an array of ``dtype`` (a view where it is one already), refusing what
    is no real number: a ``GradedgeError`` naming ``name`` and the kind it got (bool,
    complex, text, date, or an object array holding one)."""
    arr = value if isinstance(value, np.ndarray) else np.asarray(value)
    if arr.dtype.kind not in REAL_KINDS:
        if arr.dtype.kind != "O" or not all(_is_real(v) for v in arr.flat):
            raise GradedgeError(f"{name} must hold real numbers (int or float), got {_what(arr)}")
    return arr.astype(dtype, copy=False)


def check_real(name: str, value):
    """``value`` unchanged if it is one real number (an int or float, numpy's too, not a
    bool), else a ``GradedgeError`` naming ``name``."""
    if not _is_real(value):
        raise GradedgeError(f"{name} must be a real number (int or float), got {type(value).__name__} {value!r}")
    return value


def _is_real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def _what(arr: np.ndarray) -> str:
    kind = {"b": "booleans", "c": "complex numbers", "U": "text", "S": "bytes", "M": "dates", "m": "time spans",
            "V": "raw records"}.get(arr.dtype.kind)
    if kind is None:  # an object array: name the first element that is no real number
        bad = next((v for v in arr.flat if not _is_real(v)), None)
        kind = f"an object array holding {type(bad).__name__} {bad!r}"
    return f"{kind} (dtype {arr.dtype})"
