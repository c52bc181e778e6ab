"""Quoting user values in one-line messages: bounded, whatever the value.

A scenario can hold a 5,000-digit integer, a list of a million numbers, arrays nested a
thousand deep or a string with newlines; ``repr`` of those is huge, multi-line or raises
(``ValueError`` past Python's integer-string limit, ``RecursionError`` when nested). An
error message quotes at most a short prefix.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import reprlib

LIMIT = 80   # characters of a quoted value


class _Repr(reprlib.Repr):
    def __init__(self):
        super().__init__()
        self.maxlevel = 3
        self.maxlist = self.maxtuple = 8
        self.maxdict = 6
        self.maxstring = 60
        self.maxother = 60
        self.maxlong = 40

    def repr_int(self, x, level):
        if x.bit_length() > 128:   # repr() of a huge int is slow, or refused past 4,300 digits
            a = abs(x)
            digits = int(a.bit_length() * 0.30102999566)   # exact below: no str() of a huge int
            while a >= 10 ** digits:
                digits += 1
            return f"{'-' if x < 0 else ''}<an integer of {digits} digits>"
        return super().repr_int(x, level)


_repr = _Repr()


def short(value, limit: int = LIMIT) -> str:
    """``repr(value)``, but at most about ``limit`` characters, on one line, never raising."""
    try:
        text = _repr.repr(value)
    except Exception:  # noqa: BLE001 - a message must not fail
        text = f"<{type(value).__name__}>"
    text = text.replace("\n", "\\n").replace("\r", "\\r")
    return text if len(text) <= limit else text[: limit - 3] + "..."


def one_line(message: str, limit: int = 2000) -> str:
    """A message as one line (control characters escaped), at most ``limit`` characters."""
    out = "".join(ch if ch.isprintable() or ch == " " else ch.encode("unicode_escape").decode("ascii")
                  for ch in str(message))
    return out if len(out) <= limit else out[: limit - 3] + "..."


def path(p, limit: int = 120) -> str:
    """A path for a message: quoted, and its middle elided when long."""
    s = str(p)
    if len(s) > limit:
        s = s[: limit // 2 - 2] + "..." + s[-(limit // 2 - 2):]
    return repr(s)


def key(name) -> str:
    """A table key for a message: as is when short and plain, else quoted by :func:`short`."""
    s = str(name)
    if len(s) <= 40 and s.isprintable() and "`" not in s:
        return s
    return short(s, 50)


def count(n: int, noun: str, plural: str | None = None) -> str:
    """``"1 trial"``, ``"3 trials"``: a number and its noun, singular for one."""
    return f"{n} {noun if n == 1 else (plural or noun + 's')}"


# -- angles, quoted in the unit the file gave them in ------------------------------------------
# A file with `angle_unit = "deg"` is converted to radians as it is read; its messages must still
# quote the numbers the user wrote. The reader sets the unit around building the arm.

_ANGLE_UNIT = contextvars.ContextVar("armnav_angle_unit", default="rad")


@contextlib.contextmanager
def angles_quoted_in(unit: str):
    """Within this block, :func:`angle` and :func:`angle_bound` quote angles in ``unit``
    ("rad" or "deg")."""
    token = _ANGLE_UNIT.set(unit)
    try:
        yield
    finally:
        _ANGLE_UNIT.reset(token)


def _degrees(value):
    if isinstance(value, (list, tuple)):
        return [_degrees(v) for v in value]
    if isinstance(value, float) and math.isfinite(value):
        return float(f"{math.degrees(value):.12g}")   # 200, not 200.00000000000003: what was written
    return value


def angle(value) -> str:
    """An angle, or a list of them (radians), as :func:`short` quotes it, in the file's unit."""
    if _ANGLE_UNIT.get() == "deg":
        return f"{short(_degrees(value))} deg"
    return short(value)


def angle_bound(name: str, value: float) -> str:
    """A bound the checks state by name (``"pi/2"``, ``"pi"``, ``"[-2pi, 2pi]"``), or in degrees."""
    if _ANGLE_UNIT.get() == "deg":
        return f"{short(_degrees(value))} deg"
    return name
