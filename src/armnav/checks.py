"""Field checks shared by every table (scenario, [sweep], [tune]): each returns the value,
normalised, or raises a one-line :class:`~armnav.errors.ScenarioError` naming the field
(in backticks) and the value it got."""

from __future__ import annotations

import math
import sys
from typing import Any

from .errors import ScenarioError


def number(name: str, value: Any) -> float:
    """A finite number (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"`{name}` must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(f"`{name}` must be finite, got {value!r}")
    return value


def positive(name: str, value: Any) -> float:
    """A finite number > 0."""
    value = number(name, value)
    if value <= 0:
        raise ScenarioError(f"`{name}` must be > 0, got {value!r}")
    return value


def nonnegative(name: str, value: Any) -> float:
    """A finite number >= 0."""
    value = number(name, value)
    if value < 0:
        raise ScenarioError(f"`{name}` must be >= 0, got {value!r}")
    return value


def integer(name: str, value: Any, minimum: int) -> int:
    """An int (not a bool) >= minimum."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ScenarioError(f"`{name}` must be an integer >= {minimum}, got {value!r}")
    return value


RTOL_MIN = 100 * sys.float_info.epsilon   # below this the error estimate is rounding noise


def tolerances(rtol: Any, atol: Any, where: str = "") -> tuple[float, float]:
    """rtol and atol that float64 can honour: 100 eps <= rtol < 1 and atol > 0, both finite.
    (A smaller rtol is below the rounding of the state itself, so no step would pass.)"""
    rtol = positive(f"{where}rtol", rtol)
    if not RTOL_MIN <= rtol < 1:
        raise ScenarioError(f"`{where}rtol` must be within [{RTOL_MIN:.3g}, 1) (100 x float64's eps, "
                            f"below which rounding alone exceeds it), got {rtol!r}")
    return rtol, positive(f"{where}atol", atol)


def numbers(name: str, value: Any, *, positive: bool = False, length: int | None = None,
            min_length: int = 0) -> tuple[float, ...]:
    """A list of finite numbers (each > 0 with ``positive``), of ``length`` entries if given."""
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(f"`{name}` must be a list of numbers, got {value!r}")
    if length is not None and len(value) != length:
        raise ScenarioError(f"`{name}` must have {length} entries, got {len(value)}: {list(value)!r}")
    if len(value) < min_length:
        raise ScenarioError(f"`{name}` must have at least {min_length} entries, got {list(value)!r}")
    check = globals()["positive"] if positive else number
    return tuple(check(f"{name}[{i}]", v) for i, v in enumerate(value))


def scalar_or_list(name: str, value: Any, length: int, *, positive: bool = True):
    """A number (applied to every entry) or a list of exactly ``length`` numbers."""
    if isinstance(value, (list, tuple)):
        return numbers(name, value, positive=positive, length=length)
    return globals()["positive"](name, value) if positive else number(name, value)


def point(name: str, value: Any) -> tuple[float, float]:
    return numbers(name, value, length=2)  # type: ignore[return-value]


def string(name: str, value: Any) -> str:
    if not isinstance(value, str):
        raise ScenarioError(f"`{name}` must be a string, got {value!r}")
    return value


def check_keys(where: str, table: Any, known: set[str]) -> dict:
    """A table whose keys are all known (else the first unknown one is named)."""
    if not isinstance(table, dict):
        raise ScenarioError(f"`{where}` must be a table, got {table!r}")
    unknown = sorted(set(table) - known)
    if unknown:
        raise ScenarioError(f"unknown key `{where}.{unknown[0]}` (known: {', '.join(sorted(known))})")
    return table
