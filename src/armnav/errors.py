"""Exceptions and warnings. Input errors subclass ValueError so callers can catch either."""

from __future__ import annotations


class ScenarioError(ValueError):
    """Invalid input: the message names the field and the value it got."""


class DomainError(RuntimeError):
    """A fixed-step integrator would leave the domain D (some S_k <= 0).

    Carries ``t``, ``joint`` (1-based) and ``constraint`` (e.g. ``"S_3 = phimax_2 - |phi_2|"``).
    """

    def __init__(self, message: str, *, t: float, joint: int, constraint: str):
        super().__init__(message)
        self.t = t
        self.joint = joint
        self.constraint = constraint


class OrderingWarning(UserWarning):
    """The landmarks break Def. 3's ordering delta_1 < ... < delta_{h+1}."""


class OutputError(OSError):
    """An output that cannot be written (a folder that is a file, no permission, a name too
    long, a full disk...): the message names the path and the reason, in one line."""

    @classmethod
    def from_os(cls, exc: OSError, path) -> "OutputError":
        if isinstance(exc, OutputError):
            return exc
        import re
        from .text import path as show
        reason = exc.strerror or type(exc).__name__
        where = exc.filename if exc.filename is not None else path
        where = re.sub(r"/\.armnav-stage-[^/]+/", "/", str(where))   # the file's final place, not its staging
        return cls(exc.errno, f"cannot write {show(where)}: {reason}")

    def __str__(self) -> str:
        return self.strerror or super().__str__()
