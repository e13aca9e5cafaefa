"""Arrays of real numbers from what a caller passes: the one check every entry point makes.

``np.asarray(x, dtype=float)`` takes more than numbers: booleans (``True`` is 1 m),
strings (``"5.0"`` is 5 m), dates (days since 1970), and complex values with a
warning that drops their imaginary part.  A range stream given any of these is a
caller's mistake, and read as numbers it would be a silent wrong answer; so they are
refused here with the name of the argument and what it held.  NaN and ±inf stay
numbers: they are invalid *samples* (REP 117), which the detectors handle; so does
``None`` in a list or object array (NaN, as ``np.asarray(..., float)`` has always read it).
"""

from __future__ import annotations

import decimal
import math
import numbers

import numpy as np

from gradedge.errors import GradedgeError

__all__ = ["real_array", "read_only", "check_real", "is_real", "real_type", "REAL_KINDS"]

#: numpy dtype kinds that are real numbers: signed and unsigned integers, floats.
REAL_KINDS = "iuf"


def real_array(name: str, value, dtype=np.float64) -> np.ndarray:
    """``value`` as a plain ndarray of ``dtype`` (a view where it is one already),
    refusing what is no real number: a ``GradedgeError`` naming ``name`` and the kind it
    got (bool, complex, text, date, or an object array holding one).  For an integer
    ``dtype`` floats must be whole and in its range (``NaN`` or ``1.5`` is no index)."""
    arr = np.asarray(value)  # a subclass (a masked array) as its plain data, as before
    if arr.dtype.kind not in REAL_KINDS:
        if arr.dtype.kind != "O" or not all(v is None or is_real(v) for v in arr.flat):
            raise GradedgeError(f"{name} must hold real numbers (int or float), got {_what(arr)}")
        arr = np.array([_as_float(v) for v in arr.flat], dtype=np.float64).reshape(arr.shape)
    target = np.dtype(dtype)
    if target.kind in "iu" and arr.size:
        info = np.iinfo(target)
        if arr.dtype.kind == "f":
            with np.errstate(invalid="ignore"):
                whole = np.isfinite(arr) & (arr == np.round(arr)) & (arr >= info.min) & (arr <= info.max)
        elif arr.dtype != target:  # another integer type: its values in this one's range
            whole = (arr >= info.min) & (arr <= info.max)
        else:
            whole = np.ones(arr.shape, dtype=bool)
        if not whole.all():
            bad = arr[~whole].flat[0]
            raise GradedgeError(f"{name} must hold whole numbers from {info.min} to {info.max}, got {bad!r}")
    return arr.astype(target, copy=False)


def read_only(arr: np.ndarray) -> np.ndarray:
    """A read-only view of ``arr`` (``arr`` itself stays writable): what is shared — a
    scan by every detector of a comparison, the chance draws and the truth; a caller's
    arrays by a plugin — cannot be changed for the others in place; a write raises."""
    view = arr.view()
    view.flags.writeable = False
    return view


def _as_float(v) -> float:
    """An object array's element as a float: None is NaN, an int past the float range ±inf."""
    if v is None:
        return math.nan
    try:
        return float(v)
    except OverflowError:
        return math.inf if v > 0 else -math.inf


def is_real(v) -> bool:
    """Whether ``v`` is one real number: an int or a float (numpy's too, and Fractions,
    Decimals and 0-d real arrays), not a bool."""
    if isinstance(v, (bool, np.bool_)):
        return False
    if isinstance(v, (numbers.Real, decimal.Decimal)):
        return True
    return isinstance(v, np.ndarray) and v.ndim == 0 and v.dtype.kind in REAL_KINDS


def real_type(t: type) -> bool:
    """Whether every value of type ``t`` is a real number (:func:`is_real` by its type
    alone: numpy's float32 and int64, Fraction, Decimal; not bool, not ndarray, whose
    answer depends on its dtype).  The compiled kernel asks once per type."""
    return issubclass(t, (numbers.Real, decimal.Decimal)) and not issubclass(t, (bool, np.bool_))


def check_real(name: str, value):
    """``value`` unchanged if it is one real number (:func:`is_real`), else a
    ``GradedgeError`` naming ``name``."""
    if not is_real(value):
        raise GradedgeError(f"{name} must be a real number (int or float), got {type(value).__name__} {value!r}")
    return value


def _what(arr: np.ndarray) -> str:
    kind = {"b": "booleans", "c": "complex numbers", "U": "text", "S": "bytes", "M": "dates", "m": "time spans",
            "V": "raw records"}.get(arr.dtype.kind)
    if kind is None:  # an object array: name the first element that is no real number
        bad = next((v for v in arr.flat if v is not None and not is_real(v)), None)
        kind = f"an object array holding {type(bad).__name__} {bad!r}"
    return f"{kind} (dtype {arr.dtype})"
