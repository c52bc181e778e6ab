"""The step control shared by the velocity-level baselines (``cbf-qp``, ``potential-field``).

A controller is a function ``command(q, modes, points) -> v`` (the compound joint velocities
of every arm, each toward its active disk) that may raise :class:`Failed` (e.g. an infeasible
QP). The loop holds each command for one control period ``dt`` (a zero-order hold, as a real
controller at a fixed rate does), scales it into the scenario's joint speed limit by one common
factor (:mod:`armnav.core.speed_limit`, as LbCS does), switches modes by the scenario's rule (each
arm by its own), and ends

- at ``t_final``;
- at rest inside the target disk in the last mode (the end effector slower than the
  scenario's stall speed: the state no longer changes);
- stalled: slower than the stall speed elsewhere for 1% of ``t_final`` (LbCS's
  ``stop_on_stall`` rule), a local minimum or a deadlock;
- at a step that crosses a joint limit or enters an obstacle's safety disk (the judge names it);
- when the command fails, or the wall-clock budget is spent.
"""

from __future__ import annotations

import time

import numpy as np

from ..core.speed_limit import limited_velocity
from ..core.switching import RULES, target_gap
from .method import Run


class Failed(Exception):
    """A controller could not give a command (the message says why; it becomes the row's failure)."""


def run(ctx, phi0, command, deadline: float):
    """Integrate ``command(q, modes, points)`` from ``phi0`` (the compound state of every arm;
    ``modes[a]`` arm a's active disk, ``points[a]`` its P_0..P_n); returns a :class:`Run`. Each
    arm switches alone by its own rule; the run is at rest when every arm is in its last mode
    inside its target and slow, stalled when every arm is slow for 1% of ``t_final`` and some
    arm is short of its goal."""
    geo, arms = ctx.geometry, ctx.arms
    dt, t_final = ctx.dt, ctx.t_final
    phi = np.array(phi0, float)
    pts = geo.points(phi)
    rules = [RULES[ctx.scenario.control.switching](ac.model, p[-1]) for ac, p in zip(arms, pts)]
    modes = [1] * len(arms)
    ts, phis = [0.0], [phi.copy()]
    failure = None
    slow_since = None
    steps = int(np.ceil(t_final / dt - 1e-9))
    for k in range(steps):
        for a, ac in enumerate(arms):
            while modes[a] <= ac.model.h and rules[a].gap(modes[a], pts[a][-1]) <= 0:
                modes[a] += 1
        if time.perf_counter() > deadline:
            failure = f"out of time: the wall-clock budget of {ctx.budget_s:g} s ran out at t = {ts[-1]:.4g}"
            break
        try:
            v = command(phi, modes, pts)
        except Failed as exc:
            failure = f"{exc} at t = {ts[-1]:.4g}"
            break
        v = limited_velocity(np.asarray(v, float), ctx.vmax)   # one common factor for every arm
        step = min(dt, t_final - ts[-1])
        phi = phi + step * v
        pts = geo.points(phi)
        ts.append(ts[-1] + step)
        phis.append(phi.copy())
        if not (geo.margin(phi) > 0 and geo.clearance_of(pts) > 0 and geo.arm_clearance_of(pts) > 0):
            break                                   # the judge names the contact or the limit
        slow = [float(np.hypot(*(ac.arm.jacobian(p) @ v[s]))) < ac.stall_speed
                for ac, p, s in zip(arms, pts, geo.slices)]
        if all(slow):
            home = [modes[a] == ac.model.h + 1 and target_gap(ac.model, pts[a][-1]) <= 0 for a, ac in enumerate(arms)]
            if all(home):
                break                               # at rest at the target(s)
            slow_since = ts[-1] if slow_since is None else slow_since
            if ts[-1] - slow_since >= 0.01 * t_final:
                a = home.index(False)
                ac = arms[a]
                goal = "the target" if modes[a] == ac.model.h + 1 else f"landmark {modes[a]}"
                who = "" if len(arms) == 1 else f"arm {a + 1}: "
                why = ("a joint held at its limit" if geo.margin(phi) < 1e-6 else
                       "a link held at an obstacle" if geo.clearance_of(pts) < 1e-6 else
                       "a link held at another arm" if geo.arm_clearance_of(pts) < 1e-6 else "a local minimum")
                failure = f"stalled: {who}the end effector stopped short of {goal} at t = {slow_since:.4g} ({why})"
                break
        else:
            slow_since = None
    return Run(np.array(ts), np.array(phis), failure)
