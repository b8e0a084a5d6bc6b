"""Field validation, in one place: every checker raises :class:`ProblemError` naming the field.

The problem file, the option dataclasses and the shapes all validate through
these functions, so a bad value gets the same message wherever it comes from.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ProblemError
from .ranges import RANGES

FloatArray = NDArray[np.float64]

__all__ = [
    "boolean",
    "check_keys",
    "choice",
    "close_match",
    "closest",
    "integer",
    "number",
    "positive",
    "positive_vector",
    "ranged",
    "ranged_vector",
    "vector",
]

_NUMBER = (int, float, np.floating, np.integer)


def _is_number(value: Any) -> bool:
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, _NUMBER)


def integer(field: str, value: Any, low: int) -> int:
    """An integer ``>= low``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < low:
        raise ProblemError(field, f"expected an integer >= {low}, got {value!r}", value=value)
    return int(value)


def number(field: str, value: Any, low: float = -math.inf, what: str | None = None, *, strict: bool = False) -> float:
    """A finite number ``>= low`` (``> low`` when ``strict``); ``what`` says what is allowed (units)."""
    if what is None:
        what = "" if low == -math.inf else (f"> {low:g}" if strict else f">= {low:g}")
    tail = f" {what}" if what else ""
    if not _is_number(value):
        raise ProblemError(field, f"expected a number{tail}, got {value!r}", value=value, allowed=what)
    v = float(value)
    if not math.isfinite(v) or v < low or (strict and v <= low):
        raise ProblemError(field, f"expected a finite number{tail}, got {value!r}", value=value, allowed=what)
    return v


def positive(field: str, value: Any, unit: str = "[m]") -> float:
    """A finite number ``> 0``."""
    return number(field, value, 0.0, f"> 0 in {unit}", strict=True)


def boolean(field: str, value: Any) -> bool:
    """``true`` or ``false``."""
    if not isinstance(value, (bool, np.bool_)):
        raise ProblemError(field, f"expected true or false, got {value!r}", value=value, allowed="true, false")
    return bool(value)


def closest(value: Any, allowed: Iterable[str]) -> str | None:
    """The allowed word closest to a misspelt ``value`` (difflib, ignoring case), or None."""
    if not isinstance(value, str):
        return None
    by_lower = {w.lower(): w for w in allowed}
    near = difflib.get_close_matches(value.lower(), list(by_lower), n=1, cutoff=0.6)
    if not near:  # a word inside the value, or the value inside a word ("soft_finger", "allegro")
        near = [w for w in by_lower if len(w) > 2 and len(value) > 2 and (w in value.lower() or value.lower() in w)]
    return by_lower[near[0]] if near else None


def close_match(value: Any, allowed: Iterable[str]) -> str:
    """``"did you mean 'x'? "`` for the allowed word closest to a misspelt ``value``, else ``""``."""
    near = closest(value, allowed)
    return f"did you mean {near!r}? " if near else ""


def choice(field: str, value: Any, allowed: tuple[str, ...]) -> str:
    """One of ``allowed`` (a misspelt one is told the closest)."""
    if not isinstance(value, str) or value not in allowed:
        hint = close_match(value, allowed)
        raise ProblemError(field, f"got {value!r}; {hint}allowed: {', '.join(allowed)}", value=value, allowed=allowed)
    return value


def ranged(field: str, value: Any, key: str | None = None) -> float:
    """A number within the accepted range of ``key`` (default ``field``) in :data:`~graspopt.model.ranges.RANGES`.

    Raises:
        ProblemError: naming ``field`` and the range: not a number, not finite, outside it (or not an
            integer where the range is of integers).
    """
    r = RANGES[key or field]
    if r.integer:
        whole = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
        if not whole or not r.contains(float(value)):
            raise ProblemError(field, f"expected {r.text}, got {value!r}", value=value, allowed=r.text)
        return int(value)
    if not _is_number(value) or not math.isfinite(float(value)):
        raise ProblemError(field, f"expected a finite number, {r.text}, got {value!r}", value=value, allowed=r.text)
    if not r.contains(float(value)):
        hint = " (radians, not degrees)" if r.unit == "rad" else ""
        raise ProblemError(
            field, f"{float(value)!r} is outside the accepted range: {r.text}{hint}", value=value, allowed=r.text
        )
    return float(value)


def ranged_vector(field: str, value: Any, n: int = 3, key: str | None = None) -> FloatArray:
    """A list of ``n`` finite numbers within the accepted range of ``key`` (each component, or the magnitude).

    Raises:
        ProblemError: naming ``field`` (or ``field[i]``) and the range.
    """
    r = RANGES[key or field]
    v = vector(field, value, n)
    if r.per != "magnitude":
        return np.array([ranged(f"{field}[{i}]", float(x), key or field) for i, x in enumerate(v)])
    big = float(np.abs(v).max(initial=0.0))
    size = big * float(np.linalg.norm(v / big)) if big > 0.0 else 0.0  # no overflow nor underflow
    if not r.contains(size) and not r.low <= size <= r.high * (1 + 1e-12):  # a turned vector's round-off
        raise ProblemError(
            field,
            f"{v.tolist()!r} (magnitude {size:.4g}) is outside the accepted range: {r.text}",
            value=value,
            allowed=r.text,
        )
    return v


def vector(field: str, value: Any, n: int = 3) -> FloatArray:
    """A list of ``n`` finite numbers, as an array."""
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__len__") or len(value) != n:
        raise ProblemError(field, f"expected a list of {n} numbers, got {value!r}", value=value)
    return np.array([number(f"{field}[{i}]", v) for i, v in enumerate(value)])


def positive_vector(field: str, value: Any, n: int) -> FloatArray:
    """A list of ``n`` finite numbers ``> 0``, as an array."""
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__len__") or len(value) != n:
        raise ProblemError(field, f"expected a list of {n} positive numbers, got {value!r}", value=value)
    return np.array([positive(f"{field}[{i}]", v) for i, v in enumerate(value)])


def check_keys(section: str, table: Any, allowed: tuple[str, ...]) -> Mapping[str, Any]:
    """A table whose keys are all in ``allowed``."""
    if not isinstance(table, Mapping):
        raise ProblemError(section, f"expected a table of keys, got {table!r}", value=table)
    for key in table:
        if key not in allowed:
            raise ProblemError(
                f"{section}.{key}", f"unknown key; allowed in [{section}]: {', '.join(allowed)}", allowed=allowed
            )
    return table
