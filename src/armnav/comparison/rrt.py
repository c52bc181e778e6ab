"""``rrt-connect``: OMPL's RRT-Connect in joint space, through each landmark then the target.

Set up as an OMPL user would: a ``RealVectorStateSpace`` over the joint box D, a state
validity checker on armnav's own geometry (:class:`.geometry.Arm`: inside D, every link clear of
every obstacle's safety disk), ``SimpleSetup`` with ``RRTConnect`` at its default range, the
path simplified (``simplifySolution``). One plan per goal disk, in order: the goal region "end
effector inside the disk" is given to OMPL as ``GoalStates`` found by armnav's inverse
kinematics (damped least squares on eqs. 1-2, from the segment's start and random poses), each
well inside its disk. The motion checker's resolution keeps a joint step between checks near
0.01 rad. A prismatic joint's length is planned on the angles' scale (its stroke as pi,
:func:`armnav.scenario.schema.state_scale`), and time-parameterised under its own limit in length per
unit time. The path is then time-parameterised with Ruckig under the scenario's joint speed
limits (one per joint), waypoint to waypoint (phase-synchronised, so every segment is the straight joint-space
line OMPL checked, at rest at each waypoint), and replayed at the control period.

The planners share one wall-clock budget per run; a segment not solved in what is left is
"planner out of time". OMPL's random numbers are seeded once per process (``RNG.setSeed``),
so a rerun of one row draws differently from the batch: RRT rows repeat in distribution.
"""

from __future__ import annotations

import time

import numpy as np

NAME = "rrt-connect"
REQUIRES = ("ompl", "ruckig")
GOAL_STATES = 4           # IK solutions per goal disk offered to the planner
CHECK_STEP = 0.01         # rad: joint-space distance between validity checks along a motion
ACCELERATION = 10.0       # Ruckig's limits, per unit time (x the speed limit): the scenario has none
JERK = 100.0
SETTINGS = {"planner": "RRTConnect (default range)", "simplify": True, "goal_states_per_disk": GOAL_STATES,
            "check_step_rad": CHECK_STEP, "time_parameterisation": "ruckig, phase-synchronised",
            "max_acceleration": "10 x speed limit per unit time", "max_jerk": "100 x speed limit per unit time^2"}

_seeded = False


def setup(ctx):
    global _seeded
    from ompl import util as ou
    import ruckig  # noqa: F401
    ou.setLogLevel(ou.LOG_WARN)
    if not _seeded:
        ou.RNG.setSeed(int(ctx.seed) % 2_147_483_646 + 1)   # OMPL wants a 32-bit seed > 0
        _seeded = True
    _space(ctx)


def _space(ctx):
    from ompl import base as ob, geometric as og
    arm = ctx.arm
    space = ob.RealVectorStateSpace(arm.n)
    bounds = ob.RealVectorBounds(arm.n)
    for i, (lo, hi) in enumerate(arm.box / arm.unit[:, None]):   # planned on the angles' scale
        bounds.setLow(i, float(lo))
        bounds.setHigh(i, float(hi))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    n = arm.n
    unit = arm.unit
    ss.setStateValidityChecker(lambda s: arm.valid(np.array([s[i] for i in range(n)]) * unit))
    space.setup()
    ss.getSpaceInformation().setStateValidityCheckingResolution(CHECK_STEP / space.getMaximumExtent())
    ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))
    return space, ss


def _state(space, phi, unit):
    s = space.allocState()
    for i, v in enumerate(np.asarray(phi, float) / unit):
        s[i] = float(v)
    return s


def plan_path(ctx, phi0, deadline, rng):
    """Joint-space waypoints from phi0 through every disk in order; (waypoints (k, n), failure)."""
    from ompl import base as ob
    arm, model = ctx.arm, ctx.model
    waypoints = [np.array(phi0, float)]
    for p in range(1, model.h + 2):
        what = "the target" if p == model.h + 1 else f"landmark {p}"
        center, radius = model.centers[p - 1], float(model.radii[p - 1])
        goals = []
        for attempt in range(3 * GOAL_STATES):      # the segment's start first, then random seeds
            if len(goals) == GOAL_STATES or time.perf_counter() > deadline:
                break
            g = arm.ik(center, radius, [waypoints[-1]] if attempt == 0 else [], rng, tries=2)
            if g is not None:
                goals.append(g)
        if not goals:
            return np.array(waypoints), f"no inverse-kinematics pose found inside {what}'s disk"
        space, ss = _space(ctx)
        ss.setStartState(_state(space, waypoints[-1], arm.unit))
        goal = ob.GoalStates(ss.getSpaceInformation())
        for g in goals:
            goal.addState(_state(space, g, arm.unit))
        ss.setGoal(goal)
        left = deadline - time.perf_counter()
        if left <= 0 or not ss.solve(left) or not ss.haveExactSolutionPath():
            return np.array(waypoints), f"planner out of time: no path to {what} within the budget of {ctx.budget_s:g} s"
        ss.simplifySolution(max(1e-3, min(1.0, deadline - time.perf_counter())))
        path = ss.getSolutionPath()
        n = arm.n
        states = [np.array([path.getState(j)[i] for i in range(n)]) * arm.unit for j in range(path.getStateCount())]
        waypoints += states[1:]
    return np.array(waypoints), None


def time_parameterise(ctx, waypoints):
    """Sample the waypoints' Ruckig trajectory at the control period: (t, phi), stopping at t_final."""
    import ruckig
    n = ctx.arm.n
    vmax = ctx.vmax
    otg, inp, traj = ruckig.Ruckig(n), ruckig.InputParameter(n), ruckig.Trajectory(n)
    inp.max_velocity = list(map(float, vmax))
    inp.max_acceleration = [ACCELERATION * float(v) for v in vmax]
    inp.max_jerk = [JERK * float(v) for v in vmax]
    inp.synchronization = ruckig.Synchronization.Phase
    zero = [0.0] * n
    ts, phis, t0 = [0.0], [waypoints[0]], 0.0
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        if t0 >= ctx.t_final:
            break
        inp.current_position, inp.target_position = list(map(float, a)), list(map(float, b))
        inp.current_velocity = inp.current_acceleration = inp.target_velocity = inp.target_acceleration = zero
        if otg.calculate(inp, traj) not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise RuntimeError("ruckig could not time-parameterise a segment")
        dur = traj.duration
        local = np.arange(ctx.dt, dur, ctx.dt)
        for s in local:
            if t0 + s > ctx.t_final:
                break
            ts.append(t0 + s)
            phis.append(np.array(traj.at_time(s)[0]))
        t0 += dur
        if t0 <= ctx.t_final:
            ts.append(t0)
            phis.append(np.array(b, float))
    return np.array(ts), np.array(phis), t0


def run(ctx, phi0, deadline):
    rng = np.random.default_rng(ctx.row_seed)
    waypoints, failure = plan_path(ctx, phi0, deadline, rng)
    if failure is not None:
        return np.array([0.0]), np.array([phi0], float), failure
    t, phi, duration = time_parameterise(ctx, waypoints)
    if duration > ctx.t_final:
        return t, phi, f"too slow: the timed path takes {duration:.4g} > t_final = {ctx.t_final:g} under the speed limit"
    if t[-1] < ctx.t_final:               # at rest at the target to the end
        t, phi = np.append(t, ctx.t_final), np.vstack([phi, phi[-1]])
    return t, phi, None
