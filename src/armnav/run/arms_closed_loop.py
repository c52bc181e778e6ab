"""The closed loop of several arms in one combination of modes: q' = -g dL/dq for the stacked
states of every arm (MATH.md section 11), its Jacobian and events, for every integrator.

The integrators' contract is the one-arm problem's (``fun``, ``jac``, typed events with
``value(problem, y)``); the compiled one asks :meth:`ArmsDynamics.kernel_inputs` for the
composite kernel's arrays. The math is :mod:`armnav.terms.composite`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..integrators.base import Domain
from ..core.speed_limit import limited_jacobian
from ..core.switching import disk_gap, target_disk
from ..terms import composite as _arms


def _pair(a, link, b, j, model, why, verb):
    """The Outside of arm a's link (0-based) reaching point j of arm b."""
    from ..core.closed_loop import Outside
    from .arms_model import point_name
    point = point_name(j, model.models[b].n)
    what = (f"bring arm {a + 1}'s link {link + 1} onto {point} of arm {b + 1}" if verb == "bring"
            else f"jump arm {a + 1}'s link {link + 1} across {point} of arm {b + 1}")
    return Outside(what, why, link + 1, f"arm {a + 1}'s link {link + 1} clear of {point} of arm {b + 1}")


@dataclass(frozen=True)
class ArmsGoal:
    """g = the smallest gap of the arms that switch in this combination (their landmark's
    condition): an arm's switch. ``goals`` (K, 5): cx, cy, r, sign, 1 if the arm switches."""

    goals: np.ndarray
    terminal: bool = True

    def value(self, problem, y, t: float = 0.0) -> float:
        return problem.gaps(y)[0]


@dataclass(frozen=True)
class ArmsStall:
    """g = max(fastest end-effector speed - v_stall, -largest gap of any arm to its goal):
    negative only when every arm has all but stopped while some arm is short of its goal."""

    v_stall: float
    goal: ArmsGoal
    terminal: bool = False

    def value(self, problem, y, t: float = 0.0) -> float:
        return max(problem.speed(y, t) - self.v_stall, -problem.gaps(y)[1])


def goals(model, modes, rules) -> np.ndarray:
    """(K, 5) every arm's goal in its mode: its rule's disk (switching) or its target."""
    out = np.zeros((model.k, 5))
    for a, (m, p, rule) in enumerate(zip(model.models, modes, rules)):
        if p <= m.h:
            out[a, :4] = rule.disk(p)
            out[a, 4] = 1.0
        else:
            cx, cy, r, sign = target_disk(m)
            out[a, :4] = cx, cy, r, sign
    return out


class ArmsDynamics:
    """Right-hand side, Jacobian and events of the arms in the modes ``modes`` (K,)."""

    def __init__(self, model, modes, rules, v_stall: float):
        self.model = model
        self.modes = tuple(int(p) for p in modes)
        self.nfev = 0
        self.prm, self.fixed, self.jt, self.tp, self.toff = model.args(self.modes)
        self.goals = goals(model, self.modes, rules)
        self.v_stall = float(v_stall)
        vmax = model.vmax
        self.vmax = np.zeros(0) if vmax is None else np.ascontiguousarray(vmax, dtype=float)

    def _args(self):
        return self.prm, self.fixed, self.jt, self.tp, self.toff

    def events(self, watch_stall: bool = True, stop_on_stall: bool = False):
        """(names, events): the stall, the domain and the switch of this combination."""
        goal = ArmsGoal(self.goals)
        names, evs = [], []
        if watch_stall:
            names.append("stall")
            evs.append(ArmsStall(self.v_stall, goal, terminal=stop_on_stall))
        names += ["domain", "switch"]
        evs += [Domain(), goal]
        return names, evs

    def velocity(self, y, t: float = 0.0):
        """(s v, margin, fastest end-effector speed, L) at the stacked states y."""
        y = np.ascontiguousarray(y, dtype=float)
        return self.model.math.velocity_at(float(t), y, *self._args(), self.model.gain, self.vmax)

    def fun(self, t: float, y: np.ndarray) -> np.ndarray:
        self.nfev += 1
        return self.velocity(y, t)[0]

    def jac(self, t: float, y: np.ndarray) -> np.ndarray:
        y = np.ascontiguousarray(y, dtype=float)
        dv = -self.model.gain[:, None] * self.model.math.hessian_at(float(t), y, *self._args())
        if self.vmax.size == 0:
            return dv
        v = self.model.math.velocity_at(float(t), y, *self._args(), self.model.gain, np.zeros(0))[0]
        return limited_jacobian(v, dv, self.vmax)

    def domain_margin(self, y, t: float = 0.0) -> float:
        return float(self.velocity(y, t)[1])

    def outside(self, y, t: float = 0.0):
        """None when y is in D at time t, else the first margin broken (a
        :class:`armnav.core.closed_loop.Outside`): each arm's joint limits and obstacles (its one-arm
        check), then every link of one arm against every point of another (d > r_a + r_b).
        The per-stage check of a fixed-step integrator (rk4)."""
        m = self.model
        y = np.ascontiguousarray(y, dtype=float)
        qs = m.split(y)
        bad = self._each_arm(lambda a, dyn, who: dyn.outside(qs[a], t, who))
        if bad is not None or m.k < 2:
            return bad
        gaps, where = self.model.math.arm_gaps_many(y[None, :], *self._args())
        if gaps[0] > 0:
            return None
        a, link, b, j = (int(v) for v in where[0])
        return _pair(a, link, b, j, m, f" (clearance {gaps[0]:.3g} to r_a + r_b)", "bring")

    def jumped(self, y0, t0: float, y1, t1: float):
        """None when the straight move from (t0, y0) to (t1, y1), both in D, cannot have
        touched an obstacle or another arm (:func:`armnav.core.clearance.swept_slack`, an arm's
        points as disks of radius r_a + r_b), else what it may have jumped across (rk4's check
        of each step, as :meth:`armnav.core.closed_loop.ModeDynamics.jumped`)."""
        from ..core.clearance import swept_slack
        m = self.model
        q0, q1 = m.split(np.asarray(y0, float)), m.split(np.asarray(y1, float))
        bad = self._each_arm(lambda a, dyn, who: dyn.jumped(q0[a], t0, q1[a], t1, who))
        if bad is not None or m.k < 2:
            return bad
        p0, p1 = m.positions(np.asarray(y0, float)), m.positions(np.asarray(y1, float))
        for a, ma in enumerate(m.models):
            block = m.bare[a].m   # arm a's own obstacles, then the other arms' points as disks
            for b in range(m.k):
                if b == a:
                    continue
                radii = ma.obstacle_radii[block:block + len(p0[b])]
                slack = swept_slack(p0[a], p1[a], p0[b], p1[b], radii)
                link, j = divmod(int(np.argmin(slack)), slack.shape[1])
                if not slack[link, j] > 0:
                    return _pair(a, link, b, j, m, " (the step moves them farther than their clearance)", "jump")
                block += len(p0[b])
        return None

    def _each_arm(self, ask):
        """The first Outside that ``ask(a, arm a's one-arm dynamics, "arm a's ")`` gives (with
        the contact's arm set), or None: each arm's own check against its own obstacles."""
        from dataclasses import replace
        from ..core.closed_loop import ModeDynamics
        for a, (bare, p) in enumerate(zip(self.model.bare, self.modes)):
            bad = ask(a, ModeDynamics(bare, p), f"arm {a + 1}'s ")
            if bad is not None:
                return bad if bad.contact is None else replace(bad, contact=(a, *bad.contact[1:]))
        return None

    def speed(self, y, t: float = 0.0) -> float:
        return float(self.velocity(y, t)[2])

    def end_points(self, y) -> np.ndarray:
        """(K, 2) every arm's end effector at y."""
        return np.array([p[-1] for p in self.model.positions(np.asarray(y, float))])

    def gaps(self, y) -> tuple[float, float]:
        """(switch gap, stall gap) at y, as the kernel's ``terms.arms.goal_gaps``."""
        gap = self.arm_gaps(y)
        sw = gap[self.goals[:, 4] > 0]
        return (float(np.min(sw)) if sw.size else np.inf), float(np.max(gap))

    def arm_gaps(self, y) -> np.ndarray:
        """(K,) every arm's gap to its goal (``switching.disk_gap``)."""
        x = self.end_points(y).T
        g = self.goals
        return disk_gap(x, (g[:, 0], g[:, 1]), g[:, 2], g[:, 3])

    def kernel_inputs(self, events):
        """The :class:`~armnav.integrators.base.KernelCall` for ``integrators.compiled``."""
        from ..integrators.base import KernelCall, KernelInputs
        from ..integrators.compiled import slots, timing
        where, active, terminal = slots(events, (ArmsStall, Domain, ArmsGoal))
        goal = np.zeros(_arms.GHEAD + _arms.GB * self.model.k)
        goal[_arms.GHEAD:] = self.goals.ravel()
        for ev in events:
            if isinstance(ev, ArmsStall):
                goal[4] = ev.v_stall
        inputs = KernelInputs(self.prm, goal, self.fixed, self.jt, self.tp, self.toff, self.model.gain, self.vmax,
                              active, terminal)
        breaks = self.model.time_breaks
        # one specialization of the composite's kernel, with or without moving obstacles (an empty
        # tstops and no df/dt are the time-invariant run's arithmetic): it compiles once, not twice
        timed = timing(breaks) if breaks is not None else (False, np.zeros(0))
        return KernelCall(self.model.kernel, where, inputs, False, self.model.n, timed)
