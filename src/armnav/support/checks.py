"""Field checks shared by every table (scenario, [sweep], [tune], [physics]), keyword and
command-line option: each returns the value, normalised, or raises a one-line
:class:`~armnav.support.errors.ScenarioError` naming the field (in backticks) and the value it got.
Every number rule of armnav lives here; modules import them rather than write their own
(``tests/test_one_owner.py`` fails on a number check written elsewhere)."""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np

from .errors import ScenarioError
from .text import key, short


def is_real(value: Any) -> bool:
    """A Python or NumPy int or float, not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def number(name: str, value: Any) -> float:
    """A finite number (not a bool)."""
    if not is_real(value):
        raise ScenarioError(f"`{name}` must be a number, got {short(value)}")
    value = as_float(name, value)
    if not math.isfinite(value):
        raise ScenarioError(f"`{name}` must be finite, got {short(value)}")
    return value


def as_float(name: str, value) -> float:
    """``float(value)``; an integer beyond float64 (~1.8e308) is a ScenarioError, not an OverflowError."""
    try:
        return float(value)
    except OverflowError:
        raise ScenarioError(f"`{name}` must be a number below 1.8e308 in size, got {short(value)}") from None


def positive(name: str, value: Any, quote=short) -> float:
    """A finite number > 0 (``quote``: how the message quotes it, e.g. ``text.angle``)."""
    value = number(name, value)
    if value <= 0:
        raise ScenarioError(f"`{name}` must be > 0, got {quote(value)}")
    return value


def positive_option(name: str, value: Any, unit: str = "") -> float:
    """A finite number > 0 for a command-line option or keyword (``--rate``, ``--fps``): one
    message whatever is wrong (a bool, a string, NaN, an integer beyond float64, <= 0)."""
    try:
        return positive(name, value)
    except ScenarioError:
        raise ScenarioError(f"`{name}` must be a finite number > 0{unit}, got {short(value)}") from None


def finite_number(name: str, value: Any) -> float:
    """A finite number (not a bool), with one message whatever is wrong (the [physics] table's)."""
    if is_real(value):
        try:
            if math.isfinite(value):
                return float(value)
        except OverflowError:   # an integer beyond float64
            pass
    raise ScenarioError(f"`{name}` must be a finite number, got {short(value)}")


def positive_number(name: str, value: Any, unit: str = "") -> float:
    """:func:`finite_number` > 0; ``unit`` (e.g. ``" (Hz)"``) follows the bound in the message."""
    value = finite_number(name, value)
    if not value > 0:
        raise ScenarioError(f"`{name}` must be > 0{unit}, got {short(value)}")
    return value


def number_or_list(name: str, value: Any, *, allow_zero: bool):
    """A :func:`finite_number` > 0 (>= 0 with ``allow_zero``), or a non-empty list of them."""
    def one(where, x):
        x = finite_number(where, x)
        if x < 0 or (x == 0 and not allow_zero):
            raise ScenarioError(f"`{where}` must be {'>= 0' if allow_zero else '> 0'}, got {short(x)}")
        return x
    if isinstance(value, (list, tuple)):
        if not value:
            raise ScenarioError(f"`{name}` must be a number or a non-empty list, got {short(list(value))}")
        return tuple(one(f"{name}[{i}]", x) for i, x in enumerate(value))
    return one(name, value)


def nonnegative(name: str, value: Any) -> float:
    """A finite number >= 0."""
    value = number(name, value)
    if value < 0:
        raise ScenarioError(f"`{name}` must be >= 0, got {short(value)}")
    return value


def integer(name: str, value: Any, minimum: int) -> int:
    """An int (not a bool) >= minimum."""
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ScenarioError(f"`{name}` must be an integer >= {minimum}, got {short(value)}")
    return value


def integer_between(name: str, value: Any, low: int, high: int, why: str = "") -> int:
    """An int (not a bool) from ``low`` to ``high``; ``why`` (e.g. ``" (...)"``) explains the bound."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ScenarioError(f"`{name}` must be an integer from {low} to {high}{why}, got {short(value)}")
    return value


def seconds_or_none(name: str, value: Any, maximum: float):
    """None (no limit) or a number of seconds in (0, maximum]."""
    if value is not None and (not is_real(value) or not 0 < value <= maximum):
        raise ScenarioError(f"`{name}` must be None or in (0, {maximum:g}] seconds, got {short(value)}")
    return value


RTOL_MIN = 100 * sys.float_info.epsilon   # below this the error estimate is rounding noise


def tolerances(rtol: Any, atol: Any, where: str = "") -> tuple[float, float]:
    """rtol and atol that float64 can honour: 100 eps <= rtol < 1 and atol > 0, both finite.
    (A smaller rtol is below the rounding of the state itself, so no step would pass.)"""
    rtol = positive(f"{where}rtol", rtol)
    if not RTOL_MIN <= rtol < 1:
        raise ScenarioError(f"`{where}rtol` must be within [{RTOL_MIN:.3g}, 1) (100 x float64's eps, "
                            f"below which rounding alone exceeds it), got {short(rtol)}")
    return rtol, positive(f"{where}atol", atol)


def numbers(name: str, value: Any, *, positive: bool = False, length: int | None = None,
            min_length: int = 0, quote=short) -> tuple[float, ...]:
    """A list of finite numbers (each > 0 with ``positive``), of ``length`` entries if given
    (``quote``: how the messages quote the values, e.g. ``text.angle``)."""
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(f"`{name}` must be a list of numbers, got {short(value)}")
    if length is not None and len(value) != length:
        raise ScenarioError(f"`{name}` must have {length} entries, got {len(value)}: {quote(list(value))}")
    if len(value) < min_length:
        raise ScenarioError(f"`{name}` must have at least {min_length} entries, got {quote(list(value))}")
    if positive:
        return tuple(globals()["positive"](f"{name}[{i}]", v, quote) for i, v in enumerate(value))
    return tuple(number(f"{name}[{i}]", v) for i, v in enumerate(value))


def scalar_or_list(name: str, value: Any, length: int, *, positive: bool = True, quote=short):
    """A number (applied to every entry) or a list of exactly ``length`` numbers."""
    if isinstance(value, (list, tuple)):
        return numbers(name, value, positive=positive, length=length, quote=quote)
    return globals()["positive"](name, value, quote) if positive else number(name, value)


def point(name: str, value: Any) -> tuple[float, float]:
    return numbers(name, value, length=2)  # type: ignore[return-value]


def string(name: str, value: Any) -> str:
    if not isinstance(value, str):
        raise ScenarioError(f"`{name}` must be a string, got {short(value)}")
    return value


def check_keys(where: str, table: Any, known: set[str]) -> dict:
    """A table whose keys are all known (else the first unknown one is named)."""
    if not isinstance(table, dict):
        raise ScenarioError(f"`{where}` must be a table, got {short(table)}")
    unknown = sorted(set(table) - known)
    if unknown:
        raise ScenarioError(f"unknown key `{where}.{key(unknown[0])}` (known: {', '.join(sorted(known))})")
    return table
