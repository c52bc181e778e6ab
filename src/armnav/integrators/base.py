"""What integrators exchange with the driver."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np


@dataclass
class Event:
    """A scalar function g(t, y); an event is a zero crossing in ``direction`` (-1: + to -).

    ``spec`` optionally says what ``fun`` computes, for integrators that evaluate events in
    compiled code instead of calling ``fun``: ``("stall", v_stall)``, ``("domain",)`` or
    ``("gap", cx, cy, r, sign)`` for sign * (|X - c| - r).
    """

    fun: Callable[[float, np.ndarray], float]
    terminal: bool = True
    direction: int = -1
    spec: tuple | None = None


@dataclass
class Segment:
    """One mode's stretch of a run.

    ``t`` (k,) and ``y`` (k, n) are the integrator's own steps, from t0 to where it stopped;
    ``dense(t)`` evaluates the solution anywhere in between ((n,) or (n, m) for an array).
    ``event_times[i]`` lists where event i fired; ``stopped_by`` is the index of the terminal
    event that ended the segment, or None if it ran to t_end (or failed: ``success`` False).
    ``facts`` (k, 5), optional, holds per step what the result needs, computed where the
    integrator evaluated the right-hand side anyway: end effector x, y, L_p, |dX/dt| and
    max_i |v_i| (the compiled path; see ``_rodas_kernel.FX``..``FVMAX``).
    """

    t: np.ndarray
    y: np.ndarray
    dense: Callable
    event_times: list[list[float]] = field(default_factory=list)
    stopped_by: int | None = None
    nfev: int = 0
    njev: int = 0
    success: bool = True
    message: str = ""
    facts: np.ndarray | None = None
