"""Field validation, in one place: every checker raises :class:`ProblemError` naming the field.

The problem file, the option dataclasses and the shapes all validate through
these functions, so a bad value gets the same message wherever it comes from.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ProblemError

FloatArray = NDArray[np.float64]

__all__ = ["boolean", "check_keys", "choice", "integer", "number", "positive", "positive_vector", "vector"]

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


def choice(field: str, value: Any, allowed: tuple[str, ...]) -> str:
    """One of ``allowed``."""
    if not isinstance(value, str) or value not in allowed:
        raise ProblemError(field, f"got {value!r}; allowed: {', '.join(allowed)}", value=value, allowed=allowed)
    return value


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
