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
