"""Input checks shared by every layer: arrays (:func:`as_finite_array`) and option fields
(:func:`check_number`, :func:`check_integer`, :func:`check_bool`), one definition each."""

from __future__ import annotations

import math
import operator
from numbers import Integral, Real
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError, OptionsError, SelfMotionError

FloatArray = NDArray[np.float64]


#: Deepest nesting :func:`as_finite_array` accepts (a joint batch is 2, a batch of poses 3).
_MAX_NDIM = 32
_KIND_NAMES = {
    "b": "booleans",
    "c": "complex numbers",
    "U": "strings",
    "S": "bytes",
    "M": "dates (datetime64)",
    "m": "durations (timedelta64)",
    "V": "a structured array",
}


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 120 else text[:117] + "..."


def as_finite_array(
    value: Any,
    name: str,
    shape: tuple[int | None, ...] | None = None,
    error: type[SelfMotionError] = InvalidInputError,
) -> FloatArray:
    """Return ``value`` as a float64 array, checking it is finite and (optionally) its shape.

    Only real numbers are accepted: integer and floating arrays (or nested lists of Python
    numbers).  Strings (even numeric ones), booleans, complex numbers (whose imaginary part
    a float conversion would drop), dates and times, None and ragged nestings are refused, as
    are nestings deeper than 32.  ``shape`` entries that are ``None`` accept any size on that
    axis.  Problems raise ``error`` (a goal's fields raise InvalidGoalError, an experiment
    file's ExperimentError).
    """
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError, RecursionError) as exc:
        raise error(f"{name}: expected numbers (a numeric array), got {_short(value)}") from exc
    kind = raw.dtype.kind
    if kind == "O":
        flat = raw.ravel()
        if not all(is_number(v) for v in flat) or raw.ndim > _MAX_NDIM:
            raise error(f"{name}: expected numbers (a real numeric array), got {_short(value)}")
    elif kind not in "iuf" or raw.ndim > _MAX_NDIM:
        what = _KIND_NAMES.get(kind, f"dtype {raw.dtype}")
        if raw.ndim > _MAX_NDIM:
            what = f"{raw.ndim} nested levels"
        raise error(f"{name}: expected numbers (a real numeric array), got {what}: {_short(value)}")
    arr = np.asarray(raw, dtype=np.float64)
    if shape is not None:
        ok = arr.ndim == len(shape) and all(
            want is None or want == got for want, got in zip(shape, arr.shape, strict=False)
        )
        if not ok:
            want_s = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
            raise error(f"{name}: expected shape {want_s}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise error(f"{name}: contains NaN or infinite values: {arr}")
    return arr


def is_number(value: object) -> bool:
    """A real number (Python or NumPy, integer or float), not a bool."""
    return isinstance(value, Real) and not isinstance(value, bool | np.bool_)


def is_integer(value: object) -> bool:
    """An integer (Python or NumPy), not a bool."""
    return isinstance(value, Integral) and not isinstance(value, bool | np.bool_)


def check_number(
    value: object,
    name: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    error: type[SelfMotionError] = OptionsError,
) -> float:
    """``value`` as a float, checking it is a finite real number within the bounds.

    ``low``/``high`` are inclusive unless ``low_open``/``high_open``.  Bools, strings and
    complex numbers are refused (raises ``error``, an :class:`OptionsError` by default).
    """
    ok = is_number(value) and math.isfinite(float(value))  # type: ignore[arg-type]
    if ok:
        v = float(value)  # type: ignore[arg-type]
        if low is not None:
            ok = v > low if low_open else v >= low
        if ok and high is not None:
            ok = v < high if high_open else v <= high
    if not ok:
        lo = "" if low is None else ("(" if low_open else "[") + f"{low:g}"
        hi = "" if high is None else f"{high:g}" + (")" if high_open else "]")
        if low is not None and high is not None:
            want = f"a finite number in {lo}, {hi}"
        elif low is not None:
            want = f"a finite number {'>' if low_open else '>='} {low:g}"
        elif high is not None:
            want = f"a finite number {'<' if high_open else '<='} {high:g}"
        else:
            want = "a finite number"
        raise error(f"{name} must be {want}, got {value!r}")
    return float(value)  # type: ignore[arg-type]


def check_integer(
    value: object,
    name: str,
    *,
    low: int | None = None,
    high: int | None = None,
    error: type[SelfMotionError] = OptionsError,
) -> int:
    """``value`` as an int, checking it is an integer (not a bool) in [low, high]."""
    ok = is_integer(value)
    if ok and low is not None:
        ok = operator.index(value) >= low  # type: ignore[arg-type]
    if ok and high is not None:
        ok = operator.index(value) <= high  # type: ignore[arg-type]
    if not ok:
        if low is not None and high is not None:
            want = f"an integer in {low}..{high}"
        elif low is not None:
            want = f"an integer >= {low}"
        elif high is not None:
            want = f"an integer <= {high}"
        else:
            want = "an integer"
        raise error(f"{name} must be {want}, got {value!r}")
    return operator.index(value)  # type: ignore[arg-type]


def check_bool(value: object, name: str, error: type[SelfMotionError] = OptionsError) -> bool:
    """``value`` if it is a bool (Python or NumPy), else ``error``."""
    if not isinstance(value, bool | np.bool_):
        raise error(f"{name} must be a bool, got {value!r}")
    return bool(value)
