"""Reading the values of an experiment file: numbers, vectors, tables and their keys, each
refused with an :class:`~selfmotion.errors.ExperimentError` that names where it stood."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ._validate import FloatArray, as_finite_array
from .errors import ExperimentError


def vector(value: Any, where: str) -> FloatArray:
    """``value`` as a finite float array; booleans (TOML true/false) and strings are refused."""
    stack = [] if isinstance(value, np.ndarray) else [value]  # an array is a default
    while stack:
        item = stack.pop()
        if isinstance(item, list):
            stack += item
        elif isinstance(item, bool) or not isinstance(item, int | float):
            raise ExperimentError(f"{where}: expected numbers, got {item!r} in {value!r}")
    return as_finite_array(value, where, error=ExperimentError)


def number(value: Any, where: str) -> float:
    """``value`` as a finite float (a TOML integer or float, not a bool or string)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ExperimentError(f"{where}: expected a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ExperimentError(f"{where}: expected a finite number, got {value!r}")
    return out


def table(value: Any, where: str) -> Mapping[str, Any]:
    """``value`` if it is a TOML table."""
    if not isinstance(value, Mapping):
        raise ExperimentError(f"{where}: expected a table, got {value!r}")
    return value


def known_keys(entries: Mapping[str, Any], known: tuple[str, ...], where: str) -> None:
    """Refuse keys of ``entries`` not in ``known``, listing the known ones."""
    unknown = sorted(set(entries) - set(known))
    if unknown:
        raise ExperimentError(f"{where}: unknown key(s) {unknown}; known: {', '.join(known)}")


__all__ = ["known_keys", "number", "table", "vector"]
