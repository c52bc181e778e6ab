"""What integrators exchange with the driver: the typed events and the Segment.

An event is a scalar g(t, y) whose downward zero crossing (+ to -) the integrator locates
(by root-finding, not at a step boundary). There are three kinds, and every integrator
understands all three: Python integrators evaluate ``event.value(problem, y, t)`` (through the
problem's ``end_effector``, ``end_effector_speed`` and ``domain_margin``; t matters where a
term depends on it, a moving obstacle), the compiled one
evaluates the same quantities in its kernel from the event's fields.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, NamedTuple, Protocol, runtime_checkable

import numpy as np

from ..core.switching import disk_gap


@dataclass(frozen=True)
class DiskGap:
    """g = sign * (|X - c| - r), X the end effector: entering (sign 1) or leaving (sign -1,
    the paper rule's |X - X_0| reaching delta_p) a disk."""

    cx: float
    cy: float
    r: float
    sign: float = 1.0
    terminal: bool = True

    def gap(self, x) -> float:
        return disk_gap(x, (self.cx, self.cy), self.r, self.sign)

    def value(self, problem, y, t: float = 0.0) -> float:
        return self.gap(problem.end_effector(y))


@dataclass(frozen=True)
class Stall:
    """g = max(|dX/dt| - v_stall, -goal.gap(X)): negative only when the end effector has all
    but stopped while still short of its goal (MATH.md section 9)."""

    v_stall: float
    goal: DiskGap
    terminal: bool = False

    def value(self, problem, y, t: float = 0.0) -> float:
        return max(problem.end_effector_speed(y, t) - self.v_stall, -self.goal.gap(problem.end_effector(y)))


@dataclass(frozen=True)
class Domain:
    """g = the smallest margin of every term of L_p (S_k, W_ik): the run leaving D."""

    terminal: bool = True

    def value(self, problem, y, t: float = 0.0) -> float:
        return problem.domain_margin(y, t)


Event = DiskGap | Stall | Domain


@runtime_checkable
class Problem(Protocol):
    """What a mode's problem gives every integrator: one arm's
    :class:`~armnav.core.closed_loop.ModeDynamics` and the composite's
    :class:`~armnav.run.arms_closed_loop.ArmsDynamics` alike (y the stacked joint states)."""

    model: object   # the model the problem is of (a one-arm Model, or the composite's ArmsModel)

    def fun(self, t: float, y: np.ndarray) -> np.ndarray:
        """dy/dt: the commanded joint velocities (counts an evaluation)."""

    def jac(self, t: float, y: np.ndarray) -> np.ndarray:
        """d(dy/dt)/dy, exact."""

    def domain_margin(self, y: np.ndarray, t: float = 0.0) -> float:
        """The smallest margin of every term (> 0 inside D): the :class:`Domain` event's value."""

    def outside(self, y: np.ndarray, t: float = 0.0):
        """None inside D, else what left it (rk4 checks every stage)."""

    def jumped(self, y0: np.ndarray, t0: float, y1: np.ndarray, t1: float):
        """None when no link can have crossed an obstacle or another link between two states
        (rk4's step certificate), else what it may have jumped."""

    def kernel_inputs(self, events) -> KernelCall:
        """What the compiled integrator runs this mode with."""


class KernelInputs(NamedTuple):
    """A mode's inputs to the Rodas4 kernel (``_rodas_kernel.run_mode``), built by the model
    (``Model.kernel_inputs``, ``ArmsDynamics.kernel_inputs``): one record of arrays, which
    numba takes as one typed argument."""

    prm: np.ndarray       # the mode's packed scalars (terms.compose.mode_params)
    goal: np.ndarray      # the goal disk and the stall speed (``_rodas_kernel.GCX``..``VSTALL``)
    fixed: np.ndarray     # the chain (terms.chain)
    jt: np.ndarray        # the joint types' codes (empty: all revolute)
    tp: np.ndarray        # the terms' parameters, packed
    toff: np.ndarray      # and where each term's start in tp
    gain: np.ndarray      # (n,) the gains g
    vmax: np.ndarray      # (n,) the joint speed limits, or empty for none
    active: np.ndarray    # (3,) bool: which of the events (stall, domain, goal) are watched
    terminal: np.ndarray  # (3,) bool: which of them end the run


class KernelCall(NamedTuple):
    """What :meth:`Problem.kernel_inputs` gives the compiled integrator for one mode."""

    kernel: object          # the compiled kernel module (``integrators.kernels.build``)
    where: list             # the event index of each of the kernel's three slots (-1: none)
    inputs: KernelInputs
    structured: bool        # the O(n) structured solve (else a dense LU)
    n: int                  # the state's size
    timing: tuple           # (dfdt, tstops): see ``integrators.compiled.timing``


class KernelRun(NamedTuple):
    """What one call of the kernel's ``run_mode`` returns: its samples ts (k,), ys (k, n); per
    interval j the step hs[j] and dense output coef[j] (3, n); the events' times and slots; the
    slot of the terminal event that stopped it (-1: none); the evaluations; how it ended
    (``_rodas_kernel.STATUS_*``); the last step size (to resume with); and the facts (k, 6) per
    sample (``_rodas_kernel.FX``..``FVLEN``)."""

    ts: np.ndarray
    ys: np.ndarray
    hs: np.ndarray
    coef: np.ndarray
    ev_t: np.ndarray
    ev_i: np.ndarray
    stopped: int
    nfev: int
    njev: int
    status: int
    h_last: float
    facts: np.ndarray


@dataclass
class Segment:
    """One mode's stretch of a run.

    ``t`` (k,) and ``y`` (k, n) are the integrator's own steps, from t0 to where it stopped;
    ``dense(t)`` evaluates the solution anywhere in between ((n,) or (n, m) for an array).
    ``event_times[i]`` lists where event i fired; ``stopped_by`` is the index of the terminal
    event that ended the segment, or None if it ran to t_end (or failed: ``success`` False).
    ``facts`` (k, 6), optional, holds per step what the result needs, computed where the
    integrator evaluated the right-hand side anyway: end effector x, y, L_p, |dX/dt|, the
    largest |v_i| of the joints whose state is an angle and of those whose state is a length
    (0 without any; the compiled path; see ``_rodas_kernel.FX``..``FVLEN``).
    ``contact`` (arm, link, obstacle), 0-based (arm 0 for one arm), when a fixed-step
    integrator stopped (``success`` False) because its next step would cross that moving
    obstacle with that link (rk4; :class:`armnav.core.closed_loop.Outside`).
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
    contact: tuple[int, int, int] | None = None
