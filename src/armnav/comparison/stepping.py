"""The step control shared by the velocity-level baselines (``cbf-qp``, ``potential-field``).

A controller is a function ``command(phi, p, points) -> v`` (joint velocities toward mode p's
disk) that may raise :class:`Failed` (e.g. an infeasible QP). The loop holds each command for
one control period ``dt`` (a zero-order hold, as a real controller at a fixed rate does), scales
it into the scenario's joint speed limit by one common factor (:mod:`armnav.core.speed_limit`, as
LbCS does), switches modes by the scenario's rule, and ends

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


class Failed(Exception):
    """A controller could not give a command (the message says why; it becomes the row's failure)."""


def run(ctx, phi0, command, deadline: float):
    """Integrate ``command`` from ``phi0``; returns (t, phi, failure or None)."""
    model, arm = ctx.model, ctx.arm
    dt, t_final, h = ctx.dt, ctx.t_final, model.h
    phi = np.array(phi0, float)
    pts = arm.points(phi)
    rule = RULES[ctx.scenario.control.switching](model, pts[-1])
    p = 1
    ts, phis = [0.0], [phi.copy()]
    failure = None
    slow_since = None
    steps = int(np.ceil(t_final / dt - 1e-9))
    for k in range(steps):
        while p <= h and rule.gap(p, pts[-1]) <= 0:
            p += 1
        if time.perf_counter() > deadline:
            failure = f"out of time: the wall-clock budget of {ctx.budget_s:g} s ran out at t = {ts[-1]:.4g}"
            break
        try:
            v = command(phi, p, pts)
        except Failed as exc:
            failure = f"{exc} at t = {ts[-1]:.4g}"
            break
        v = limited_velocity(np.asarray(v, float), ctx.vmax)
        step = min(dt, t_final - ts[-1])
        phi = phi + step * v
        pts = arm.points(phi)
        ts.append(ts[-1] + step)
        phis.append(phi.copy())
        if not (arm.margin(phi) > 0 and arm.clearance(phi) > 0):
            break                                   # the judge names the contact or the limit
        speed = float(np.hypot(*(arm.jacobian(pts) @ v)))
        if speed < ctx.stall_speed:
            if p == h + 1 and target_gap(model, pts[-1]) <= 0:
                break                               # at rest at the target
            slow_since = ts[-1] if slow_since is None else slow_since
            if ts[-1] - slow_since >= 0.01 * t_final:
                goal = "the target" if p == h + 1 else f"landmark {p}"
                why = ("a joint held at its limit" if arm.margin(phi) < 1e-6 else
                       "a link held at an obstacle" if arm.clearance(phi) < 1e-6 else "a local minimum")
                failure = f"stalled: the end effector stopped short of {goal} at t = {slow_since:.4g} ({why})"
                break
        else:
            slow_since = None
    return np.array(ts), np.array(phis), failure
