"""The online controller of several arms (MATH.md section 11): what
:class:`~armnav.run.controller.Controller` is for one arm, on the stacked joint states.

``ArmsController(scenario).command(q, t)`` takes the *measured* states of every arm (arm 1's,
then arm 2's, ...) and returns their velocity commands: the composite's right-hand side in the
current combination of modes (:class:`~armnav.run.arms_closed_loop.ArmsDynamics`, the very
function the integrators step with), each arm advancing its own mode by its switching rule at
the first sample at or past its crossing (forward only), as the driver of several arms does by
root-finding.
"""

from __future__ import annotations

import numpy as np

from ..core.switching import RULES
from .arms_closed_loop import ArmsDynamics
from .arms_model import ArmsModel
from .controller import MOVING, OUTSIDE, REACHED, STALLED


class ArmsController:
    """The velocity controller of K arms, for measured stacked states (n_1 + ... + n_K,).

    ``modes`` (K,) is each arm's mode 1..h_a+1; ``status`` what the run would report now:
    ``"outside"`` (q outside D: a joint limit, an obstacle or another arm; the command is then
    zero), ``"reached"`` (every arm in its target disk past its landmarks), ``"stalled"`` (every
    arm's end effector slower than the stall speed while some arm is short of its goal, as the
    driver's stall event) or ``"moving"``; ``arm_reached`` (K,) which arms are in their target.
    ``switch_times[a]`` the times of arm a's switches; ``margin`` the composite's domain margin
    and ``speed`` the fastest end-effector speed at the last command.
    """

    def __init__(self, scenario):
        from .arms_driver import stall_speed
        self.scenario = scenario
        self.model = ArmsModel.from_scenario(scenario)
        self.stall_speed = stall_speed(scenario, self.model)
        self.reset()

    @property
    def n(self) -> int:
        return self.model.n

    @property
    def k(self) -> int:
        return self.model.k

    def reset(self) -> None:
        """Mode 1 for every arm; the next command fixes each arm's X_0 (rule ``paper``)."""
        self.modes = (1,) * self.k
        self.status = MOVING
        self.switch_times: list[list[float]] = [[] for _ in range(self.k)]
        self.arm_reached = [False] * self.k
        self.margin = self.speed = float("nan")
        self._rules = None
        self._dyn: dict = {}

    def _dynamics(self) -> ArmsDynamics:
        dyn = self._dyn.get(self.modes)
        if dyn is None:
            dyn = self._dyn[self.modes] = ArmsDynamics(self.model, self.modes, self._rules, self.stall_speed)
        return dyn

    def command(self, q, t: float = 0.0) -> np.ndarray:
        """The stacked velocity commands (n,) for the measured stacked states q (n,) at time t."""
        q = np.ascontiguousarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ValueError(f"`q` must have shape ({self.n},), got {q.shape}")
        ends = [p[-1] for p in self.model.positions(q)]
        if self._rules is None:
            self._rules = [RULES[sc.control.switching](m, x0)
                           for sc, m, x0 in zip(self.scenario.arms, self.model.models, ends)]
        modes = list(self.modes)
        for a, (m, rule) in enumerate(zip(self.model.models, self._rules)):
            while modes[a] <= m.h and rule.gap(modes[a], ends[a]) <= 0:   # forward only
                modes[a] += 1
                self.switch_times[a].append(float(t))
        self.modes = tuple(modes)
        dyn = self._dynamics()
        v, margin, speed, _ = dyn.velocity(q, t)
        self.margin, self.speed = float(margin), float(speed)
        gaps = dyn.arm_gaps(q)
        self.arm_reached = [bool(p == m.h + 1 and g <= 0) for p, m, g in zip(self.modes, self.model.models, gaps)]
        if not margin > 0:
            self.status = OUTSIDE
            return np.zeros(self.n)
        if all(self.arm_reached):
            self.status = REACHED
        elif speed < self.stall_speed and np.max(gaps) > 0:
            self.status = STALLED
        else:
            self.status = MOVING
        return v

    def goal_gaps(self, q) -> np.ndarray:
        """(K,) each arm's gap to what its mode needs at q (<= 0: met)."""
        return self._dynamics().arm_gaps(np.asarray(q, float))
