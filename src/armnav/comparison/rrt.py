"""``rrt-connect``: OMPL's RRT-Connect in joint space, through each landmark then the target.

With several arms it plans in the compound joint space (every arm's joints in one
``RealVectorStateSpace``, validity the arms apart too: :class:`.geometry.Arms`), as OMPL's users
are told to plan several robots; segment j takes every arm to its own disk j at once.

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

from .method import Method, Run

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


def seed_ompl(seed: int) -> None:
    """Seed OMPL's random numbers once per process (it warns, and ignores, a later seed)."""
    global _seeded
    from ompl import util as ou
    ou.setLogLevel(ou.LOG_WARN)
    if not _seeded:
        ou.RNG.setSeed(int(seed) % 2_147_483_646 + 1)   # OMPL wants a 32-bit seed > 0
        _seeded = True


def setup(ctx):
    import ruckig  # noqa: F401
    seed_ompl(ctx.seed)
    _space(ctx)


def _space(ctx):
    from ompl import base as ob, geometric as og
    geo = ctx.geometry
    space = ob.RealVectorStateSpace(geo.n)
    bounds = ob.RealVectorBounds(geo.n)
    for i, (lo, hi) in enumerate(geo.box / geo.unit[:, None]):   # planned on the angles' scale
        bounds.setLow(i, float(lo))
        bounds.setHigh(i, float(hi))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    n = geo.n
    unit = geo.unit
    ss.setStateValidityChecker(lambda s: geo.valid(np.array([s[i] for i in range(n)]) * unit))
    space.setup()
    ss.getSpaceInformation().setStateValidityCheckingResolution(CHECK_STEP / space.getMaximumExtent())
    ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))
    return space, ss


def _state(space, phi, unit):
    s = space.allocState()
    for i, v in enumerate(np.asarray(phi, float) / unit):
        s[i] = float(v)
    return s


def _goal_pose(ctx, goals, start, attempt, rng):
    """One compound goal pose: every arm's inverse kinematics into its own disk (from its place
    in ``start`` first), valid together (apart from each other); None when some arm finds none."""
    parts = []
    for ac, s, (center, radius) in zip(ctx.arms, ctx.geometry.slices, goals):
        g = ac.arm.ik(center, radius, [start[s]] if attempt == 0 else [], rng, tries=2)
        if g is None:
            return None
        parts.append(g)
    pose = np.concatenate(parts)
    return pose if ctx.geometry.k == 1 or ctx.geometry.valid(pose) else None


def _segment_goals(ctx, j):
    """Segment j's disk of every arm (its landmark j, or its target once past its landmarks),
    what to call the goal and its disk(s)."""
    goals, names = [], []
    for a, ac in enumerate(ctx.arms):
        p = min(j, ac.model.h + 1)
        goals.append((ac.model.centers[p - 1], float(ac.model.radii[p - 1])))
        what = "target" if p == ac.model.h + 1 else f"landmark {p}"
        names.append(f"arm {a + 1}'s {what}")
    if len(ctx.arms) == 1:
        what = "the target" if j == ctx.arms[0].model.h + 1 else f"landmark {j}"
        return goals, what, f"{what}'s disk"
    return goals, " and ".join(names), "the disks of " + " and ".join(names)


def plan_path(ctx, phi0, deadline, rng):
    """Compound joint-space waypoints from phi0 through every disk in order (with several arms,
    segment j takes every arm to its disk j at once, an arm past its landmarks to its target:
    one plan in the compound space per segment, as OMPL users plan several arms); (waypoints (k,
    n), failure)."""
    from ompl import base as ob
    geo = ctx.geometry
    waypoints = [np.array(phi0, float)]
    for j in range(1, max(ac.model.h for ac in ctx.arms) + 2):
        disks, what, where = _segment_goals(ctx, j)
        goals = []
        for attempt in range(3 * GOAL_STATES):      # the segment's start first, then random seeds
            if len(goals) == GOAL_STATES or time.perf_counter() > deadline:
                break
            g = _goal_pose(ctx, disks, waypoints[-1], attempt, rng)
            if g is not None:
                goals.append(g)
        if not goals:
            return np.array(waypoints), f"no inverse-kinematics pose found inside {where}"
        space, ss = _space(ctx)
        ss.setStartState(_state(space, waypoints[-1], geo.unit))
        goal = ob.GoalStates(ss.getSpaceInformation())
        for g in goals:
            goal.addState(_state(space, g, geo.unit))
        ss.setGoal(goal)
        left = deadline - time.perf_counter()
        if left <= 0 or not ss.solve(left) or not ss.haveExactSolutionPath():
            return np.array(waypoints), (f"planner out of time: no path to {what} within the budget of "
                                         f"{ctx.budget_s:g} s")
        ss.simplifySolution(max(1e-3, min(1.0, deadline - time.perf_counter())))
        path = ss.getSolutionPath()
        n = geo.n
        states = [np.array([path.getState(w)[i] for i in range(n)]) * geo.unit for w in range(path.getStateCount())]
        waypoints += states[1:]
    return np.array(waypoints), None


def time_parameterise(ctx, waypoints):
    """Sample the waypoints' Ruckig trajectory at the control period: (t, phi), stopping at t_final."""
    import ruckig
    n = ctx.geometry.n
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
        return Run.failed(phi0, failure)
    t, phi, duration = time_parameterise(ctx, waypoints)
    if duration > ctx.t_final:
        return Run(t, phi, f"too slow: the timed path takes {duration:.4g} > t_final = {ctx.t_final:g} under the "
                           f"speed limit")
    if t[-1] < ctx.t_final:               # at rest at the target to the end
        t, phi = np.append(t, ctx.t_final), np.vstack([phi, phi[-1]])
    return Run(t, phi)


METHOD = Method(NAME, setup, run, requires=REQUIRES, settings=SETTINGS)
