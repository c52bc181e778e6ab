"""`armnav plan` on OMPL's planar problems (issue 26): corridor and constricted, n links, through
the scenario keys of SPEC26, against OMPL's RRT-Connect in the same run (ratios only).

    PYTHONPATH=src python benchmarks/plan_polygons.py [--n 10] [--repeats 5] [--ompl-runs 10]

For each problem (armnav.scenario.ompl_problems, OMPL's published geometry, not turned: every
joint in [-pi, pi] as `[arm] angle_limits`, `self_collision = true`, the polygons as
`[[obstacles]] polygon`, the box as `[workspace] bounds`, the target disk OMPL's goal
tolerance 1e-3):

- the reactive controller alone (one run of the scenario as given),
- ``armnav.plan`` (what `armnav plan` runs; budget 60 s, seed 0), warm (compiled first), its
  wall time the median of ``--repeats``; the planned run checked independently with OMPL's
  validity rules on every sample (every joint P_1..P_n strictly inside the box and outside
  every polygon, no link crossing a polygon's edge or another non-neighbouring link) and the end
  effector's distance to the goal,
- OMPL RRT-Connect as in the issue (the pip wheel, a Python validity checker with OMPL's rules,
  the state space [-pi, pi]^n, motion checks 0.01 rad apart, four inverse-kinematics goal states
  handed to it as ``GoalStates``), ``--ompl-runs`` solves (OMPL seeded once, 1): success and the
  median compute of ``solve`` alone (the IK time printed beside it, not counted).

Prints plan's time as a ratio to RRT-Connect's median in the same run.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import armnav
from armnav.scenario.ompl_problems import problem
from armnav.scenario.schema import Arm, Control, Landmark, Polygon, Scenario, Simulation, Workspace

T_FINAL = 2000.0   # model time: the planned constricted run enters the 1e-3 disk near t = 1900


def scenario(pb) -> Scenario:
    """The problem as an armnav scenario through SPEC26's keys (the target: OMPL's goal tolerance)."""
    return Scenario(arm=Arm(base=tuple(pb.base), lengths=tuple(pb.lengths), initial_angles=tuple(pb.start),
                            angle_limits=tuple(map(tuple, pb.angle_limits)), self_collision=True),
                    landmarks=(), target=Landmark(tuple(pb.goal), pb.goal_tolerance, 0.5),
                    control=Control(xi=1.0, gain=0.5, tau=1e-6, switching="reach"),
                    simulation=Simulation(t_final=T_FINAL),
                    polygons=tuple(Polygon(tuple(map(tuple, v))) for v in pb.polygons),
                    workspace=Workspace(tuple(map(tuple, pb.bounds))))


def _cross(a, b, c, d) -> np.ndarray:
    """Whether segments [a, b] and [c, d] properly cross (arrays of points, broadcast)."""
    def orient(p, q, r):
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
    return (orient(a, b, c) * orient(a, b, d) < 0) & (orient(c, d, a) * orient(c, d, b) < 0)


def validity(pb):
    """OMPL's rules for the PolyWorld (PlanarManipulatorPolyWorld / its state validity checker)."""
    (x0, x1), (y0, y1) = pb.bounds
    edges = np.concatenate([np.stack([v, np.roll(v, -1, axis=0)], axis=1) for v in pb.polygons])   # (E, 2, 2)
    n = pb.n
    ii, jj = np.triu_indices(n, 2)          # non-neighbouring link pairs

    def inside(pts, v):
        c = [(v[(k + 1) % len(v), 0] - v[k, 0]) * (pts[:, 1] - v[k, 1])
             - (v[(k + 1) % len(v), 1] - v[k, 1]) * (pts[:, 0] - v[k, 0]) for k in range(len(v))]
        c = np.array(c)
        return np.all(c > 0, axis=0) | np.all(c < 0, axis=0)

    def valid(q) -> bool:
        pts = pb.points(q)
        j = pts[1:]
        if not (np.all(j[:, 0] > x0) and np.all(j[:, 0] < x1) and np.all(j[:, 1] > y0) and np.all(j[:, 1] < y1)):
            return False
        if any(np.any(inside(j, v)) for v in pb.polygons):
            return False
        a, b = pts[:-1, None, :], pts[1:, None, :]
        if np.any(_cross(a, b, edges[None, :, 0], edges[None, :, 1])):
            return False
        return not np.any(_cross(pts[ii], pts[ii + 1], pts[jj], pts[jj + 1]))
    return valid


def ik_goals(pb, valid, count: int, rng, tries: int = 4000) -> list[np.ndarray]:
    """``count`` valid joint states with the end effector on the goal (damped least squares on
    eqs. 1-2 from random states in [-pi, pi]^n)."""
    out = []
    for _ in range(tries):
        q = rng.uniform(-math.pi, math.pi, pb.n)
        for _ in range(100):
            pts = pb.points(q)
            e = pb.goal - pts[-1]
            if np.hypot(*e) < 1e-6:
                break
            h = np.cumsum(q)
            # d(tip)/dq_i = sum over links k >= i of l_k (-sin h_k, cos h_k)
            step = pb.lengths[:, None] * np.c_[-np.sin(h), np.cos(h)]
            jac = np.cumsum(step[::-1], axis=0)[::-1].T        # (2, n)
            q = q + jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(2), e)
            q = (q + math.pi) % (2 * math.pi) - math.pi
        if np.hypot(*(pb.goal - pb.points(q)[-1])) < 0.5 * pb.goal_tolerance and valid(q):
            out.append(q)
            if len(out) == count:
                break
    return out


def rrt_connect(pb, valid, goals, budget_s: float = 60.0):
    """One RRT-Connect solve: (solved, seconds of ``solve``)."""
    from ompl import base as ob, geometric as og
    n = pb.n
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    bounds.setLow(-math.pi)
    bounds.setHigh(math.pi)
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: valid(np.array([s[i] for i in range(n)])))
    space.setup()
    ss.getSpaceInformation().setStateValidityCheckingResolution(0.01 / space.getMaximumExtent())
    ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))

    def state(q):
        s = space.allocState()
        for i, v in enumerate(q):
            s[i] = float(v)
        return s
    ss.setStartState(state(pb.start))
    goal = ob.GoalStates(ss.getSpaceInformation())
    for g in goals:
        goal.addState(state(g))
    ss.setGoal(goal)
    t = time.perf_counter()
    solved = ss.solve(budget_s)
    took = time.perf_counter() - t
    return bool(solved) and ss.haveExactSolutionPath(), took


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--ompl-runs", type=int, default=10)
    ap.add_argument("--problems", default="corridor,constricted")
    args = ap.parse_args(argv)
    from ompl import util as ou
    ou.setLogLevel(ou.LOG_WARN)
    ou.RNG.setSeed(1)   # once per process (OMPL ignores a later seed)
    for name in args.problems.split(","):
        pb = problem(name, args.n)
        sc = scenario(pb)
        valid = validity(pb)
        assert valid(pb.start)
        armnav.simulate(sc)   # compiles (once per installation: the geometric kernel is disk-cached)
        given = armnav.simulate(sc)
        gap = float(np.hypot(*(given.final_end_effector - pb.goal)))
        times, p = [], None
        for _ in range(args.repeats):
            t = time.perf_counter()
            p = armnav.plan(sc, budget_s=60.0, seed=0)
            times.append(time.perf_counter() - t)
        r = p.result
        ok = all(valid(q) for q in r.angles)
        miss = float(np.hypot(*(r.final_end_effector - pb.goal)))
        rng = np.random.default_rng(1)
        t = time.perf_counter()
        goals = ik_goals(pb, valid, 4, rng)
        ik_s = time.perf_counter() - t
        runs = [rrt_connect(pb, valid, goals) for _ in range(args.ompl_runs)] if goals else []
        solved = [s for s, _ in runs]
        ompl_med = float(np.median([s for _, s in runs])) if runs else math.nan
        plan_med = float(np.median(times))
        print(f"\n[{name} n={args.n}] reactive alone: {given.status}, end effector {gap:.3g} from the goal")
        print(f"  armnav plan: {'reached' if p.reached else 'NOT reached'} ({p.reason}); "
              f"{len([a for a in p.attempts if a.stage != 'final'])} trials, {len(p.auto_landmarks)} automatic "
              f"landmarks; end effector {miss:.2g} from the goal (<= 1e-3: {miss <= pb.goal_tolerance}); "
              f"OMPL's validity on all {len(r.angles)} samples: {ok}; proof checks: {r.proof_ok}")
        print(f"  RRT-Connect: {sum(solved)}/{len(runs)} solved with {len(goals)} IK goal states "
              f"(IK {ik_s / max(ompl_med, 1e-12):.2f}x its median solve, not counted)")
        print(f"  plan time / RRT-Connect median solve time: {plan_med / ompl_med:.2f} "
              f"(plan: median of {args.repeats}; spread {min(times) / ompl_med:.2f}-{max(times) / ompl_med:.2f})")


if __name__ == "__main__":
    main()
