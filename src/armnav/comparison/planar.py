"""OMPL's planar problems (corridor, constricted, horn: :mod:`armnav.scenario.ompl_problems`)
against OMPL's own planners, with OMPL's validity rules (issue 26).

``armnav compare --problem corridor --n 10`` runs every method ``runs`` times on one problem:

- ``rrt-connect`` and ``kpiece1``: OMPL's ``RRTConnect`` and ``KPIECE1`` (their defaults: range,
  goal bias, KPIECE1's default projection of a ``RealVectorStateSpace``) as the demos set them up
  (``demos/PlanarManipulator/PlanarManipulatorDemo.cpp``, ``demos/KinematicChainBenchmark.cpp``):
  every joint in [-pi, pi], the validity checker :class:`World` (OMPL's rules, below) called from
  Python, a motion checked at a resolution of 0.001 of the space's extent (the demo's). The goal
  of corridor and constricted is OMPL's ``PlanarManipulatorIKGoal``: end effector within 1e-3 of
  the goal point, any orientation, its samples drawn as the demo draws them (inverse kinematics
  from a random seed, kept when valid; damped least squares here, FABRIK there; the seeds'
  spread is narrower than the demo's, :func:`goal_samples` says why),
  handed to the planners as ``GoalStates`` (``GOAL_STATES`` of them, drawn within the run's
  budget, their time counted). The horn's goal is OMPL's joint state (pi - 0.001, 0, .., 0).
- ``lbcs``: :func:`armnav.simulate` on the problem as a scenario file states it
  (:func:`lbcs_scenario`: issue 26's keys, ``angle_limits`` [-pi, pi], ``self_collision``, the
  polygons, walls and box; MATH.md section 12's terms), the target a disk of radius 1e-3 at
  the goal point. ``cbf-qp`` and ``potential-field``: :mod:`armnav.comparison`'s baselines on that
  scenario, with the same shapes as constraints and repulsion
  (:class:`armnav.comparison.geometry.Shapes`).

One success definition for every method: the path, sampled (a planner's at 0.01 rad per joint
between its waypoints, a run's at its output times), is valid at every sample by :class:`World`
and ends with the end effector within the goal tolerance (of horn, for OMPL's planners: the joint
state within it, OMPL's goal; the task-space methods have its end effector point as their target).
Compute time is wall-clock per run after set-up; path length is the end effector's in the plane. OMPL's
planners run ``runs`` times (seeded once per process); the deterministic methods repeat exactly
and run REPEATS times, for the median of their compute time.

OMPL's validity rules (``PlanarManipulatorStateValidityChecker.h``, ``KinematicChain.h``): every
joint P_1..P_n strictly inside the box, no joint inside a polygon, no link crossing a polygon's
edge or a wall, no two links crossing (neighbours share a joint and are left free, as OMPL's
tests let a shared end point pass).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..support import checks
from ..support.errors import ScenarioError
from .geometry import crossing

METHODS = ("rrt-connect", "kpiece1", "lbcs", "cbf-qp", "potential-field")
SCENARIO_METHODS = ("lbcs", "cbf-qp", "potential-field")   # run on the problem as a scenario
REPEATS = 3                # runs of a deterministic method (they repeat exactly): the compute time's median
OUTPUTS = ("compare.json", "compare.csv")
GOAL_STATES = 4            # IK goal samples per run handed to the planners
RESOLUTION = 0.001         # the demo's setStateValidityCheckingResolution
SAMPLE_STEP = 0.01         # rad per joint between the judge's samples of a planner's path
DEFAULT_RUNS = 10
DEFAULT_BUDGET_S = 10.0


class World:
    """A problem's OMPL validity and kinematics (numpy; independent of armnav's terms)."""

    def __init__(self, pb):
        self.pb = pb
        self.n = pb.n
        edges = [np.stack([v, np.roll(v, -1, axis=0)], axis=1) for v in pb.polygons]   # (m_k, 2, 2)
        segs = np.concatenate(edges + [np.asarray(pb.segments, float).reshape(-1, 2, 2)])
        self.e0, self.e1 = segs[:, 0], segs[:, 1]
        self.polys = [np.asarray(v, float) for v in pb.polygons]
        i, j = np.triu_indices(pb.n, 2)          # links that are not neighbours
        self.pairs = (i, j)
        self.bounds = None if pb.bounds is None else np.asarray(pb.bounds, float)
        # the compiled checker's records
        self._base, self._lengths = np.asarray(pb.base, float), np.asarray(pb.lengths, float)
        self._bounds = np.full(4, np.nan) if self.bounds is None else self.bounds.ravel().copy()
        self._edges = np.ascontiguousarray(np.c_[self.e0, self.e1]).reshape(-1, 4)
        self._poly_start = np.concatenate([[0], np.cumsum([len(v) for v in pb.polygons])]).astype(np.int64)
        self._pts = np.empty((pb.n + 1, 2))
        self._goal = np.asarray(pb.goal, float)

    def valid(self, q) -> bool:
        """OMPL's rules (the module's docstring), compiled."""
        from ._planar_kernels import valid
        return bool(valid(np.ascontiguousarray(q, dtype=float), self._base, self._lengths, self._bounds,
                          self._edges, self._poly_start, bool(self.pb.self_collision), self._pts))

    def points(self, q) -> np.ndarray:
        """P_0..P_n (eq. 1) of one state (n,) or many (k, n)."""
        q = np.asarray(q, float)
        heading = np.cumsum(q, axis=-1)
        steps = self.pb.lengths[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
        out = np.empty(q.shape[:-1] + (self.n + 1, 2))
        out[..., 0, :] = self.pb.base
        out[..., 1:, :] = self.pb.base + np.cumsum(steps, axis=-2)
        return out

    def valid_reference(self, q) -> bool:
        """The same rules in NumPy (slow: the reference the compiled checker is tested against)."""
        pts = self.points(q)
        joints = pts[1:]
        if self.bounds is not None:
            (x0, x1), (y0, y1) = self.bounds
            if not (np.all(joints[:, 0] > x0) and np.all(joints[:, 0] < x1) and np.all(joints[:, 1] > y0)
                    and np.all(joints[:, 1] < y1)):
                return False
        for v in self.polys:                     # inside a convex polygon: left of every edge (either orientation)
            u = np.roll(v, -1, axis=0) - v
            side = (u[None, :, 0] * (joints[:, None, 1] - v[None, :, 1])
                    - u[None, :, 1] * (joints[:, None, 0] - v[None, :, 0]))
            if np.any(np.all(side > 0, axis=1) | np.all(side < 0, axis=1)):
                return False
        a, b = pts[:-1], pts[1:]
        if len(self.e0) and crossing(a[:, None], b[:, None], self.e0[None], self.e1[None]).any():
            return False
        if self.pb.self_collision:
            i, j = self.pairs
            if crossing(a[i], b[i], a[j], b[j]).any():
                return False
        return True

    def end_effector(self, q) -> np.ndarray:
        return self.points(q)[..., -1, :]

    def at_goal(self, q) -> bool:
        pb = self.pb
        if pb.goal_angles is not None:
            return bool(np.max(np.abs(np.asarray(q, float) - pb.goal_angles)) <= pb.goal_tolerance)
        return bool(np.hypot(*(self.end_effector(q) - pb.goal)) <= pb.goal_tolerance)

    def ik(self, seed, iterations: int = 100, damping: float = 1e-3):
        """Damped least squares on eq. (1) from ``seed`` to within half the goal tolerance (any
        orientation), the joints kept in [-pi, pi]; the pose, or None."""
        from ._planar_kernels import ik
        q = np.array(seed, float)
        ok = ik(q, self._base, self._lengths, self._goal, float(self.pb.goal_tolerance), iterations, damping,
                self._pts)
        return q if ok else None


@dataclass
class PlanarRow:
    """One run of one method: a line of compare.csv."""

    method: str
    run: int
    reached: bool
    compute_s: float
    path_length: float | None
    failure: str = ""


@dataclass
class PlanarComparison:
    problem: str
    n: int
    rows: list
    settings: dict
    methods: dict = field(default_factory=dict)

    def summary(self) -> dict:
        return {"settings": self.settings, "methods": self.methods}

    def csv_text(self) -> str:
        import csv
        import io
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["method", "run", "reached", "compute_s", "path_length", "failure"])
        for r in self.rows:
            w.writerow([r.method, r.run, "true" if r.reached else "false", repr(r.compute_s),
                        "" if r.path_length is None else repr(r.path_length), r.failure])
        return buf.getvalue()

    def table(self) -> str:
        lines = [f"{self.problem}, n = {self.n}: {self.settings['runs']} runs of OMPL's planners ({REPEATS} of the "
                 f"deterministic methods), {self.settings['budget_s']:g} s each",
                 "", "| method | solved | median compute [s] | median path length |", "| --- | --- | --- | --- |"]
        for name, s in self.methods.items():
            med = "-" if s["median_path_length"] is None else f"{s['median_path_length']:.3g}"
            lines.append(f"| `{name}` | {s['solved']}/{s['runs']} | {s['median_compute_s']:.3g} | {med} |")
        return "\n".join(lines)


def _end_effector_length(world, q) -> float:
    x = world.end_effector(q)
    return float(np.sum(np.hypot(*np.diff(x, axis=0).T))) if len(x) > 1 else 0.0


def sampled(waypoints) -> np.ndarray:
    """The straight joint-space motions between waypoints at most SAMPLE_STEP apart per joint."""
    out = [waypoints[0]]
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        k = max(1, int(math.ceil(np.max(np.abs(b - a)) / SAMPLE_STEP)))
        out.extend(a + (b - a) * (s / k) for s in range(1, k + 1))
    return np.array(out)


def judge_path(world, q, task_space: bool = False) -> tuple[bool, str]:
    """Valid at every sample and at the goal at the end (``task_space``: the end effector within
    the tolerance of the goal point, whatever the goal's joint state): (reached, failure)."""
    for k, row in enumerate(q):
        if not world.valid(row):
            return False, f"invalid state at sample {k} of {len(q)} (OMPL's rules)"
    tip = world.end_effector(q[-1]) if task_space else None
    goal = world.pb.goal if world.pb.goal_angles is None else world.end_effector(world.pb.goal_angles)
    if task_space and not np.hypot(*(tip - goal)) <= world.pb.goal_tolerance:
        return False, "not at the goal at the end"
    if not task_space and not world.at_goal(q[-1]):
        return False, "not at the goal at the end"
    return True, ""


def _ompl_setup(world, planner: str):
    from ompl import base as ob, geometric as og
    n = world.n
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    bounds.setLow(-math.pi)
    bounds.setHigh(math.pi)
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    ss.setStateValidityChecker(lambda s: world.valid(np.array([s[i] for i in range(n)])))
    ss.getSpaceInformation().setStateValidityCheckingResolution(RESOLUTION)
    si = ss.getSpaceInformation()
    ss.setPlanner(og.RRTConnect(si) if planner == "rrt-connect" else og.KPIECE1(si))
    return space, ss


def _state(space, q):
    s = space.allocState()
    for i, v in enumerate(q):
        s[i] = float(v)
    return s


def goal_samples(world, rng, deadline, count: int = GOAL_STATES) -> list:
    """OMPL's IK goal: valid poses with the end effector within the tolerance, from random seeds:
    uniform in [-pi, pi]^n / sqrt(n) (a chain bent by ~pi in all, a random walk's spread), not
    OMPL's [-pi, pi]^n, from which the poses of 20 links found by inverse kinematics nearly
    always cross themselves (0 valid of 18,591 on corridor, 0 of 19,090 on constricted; 3,183
    and 65 valid in the same 3 s with these seeds)."""
    if world.pb.goal_angles is not None:
        return [np.array(world.pb.goal_angles, float)]
    out = []
    spread = math.pi / math.sqrt(world.n)
    while len(out) < count and time.perf_counter() < deadline:
        q = world.ik(rng.uniform(-spread, spread, world.n))
        if q is not None and world.valid(q):
            out.append(q)
    return out


def run_planner(world, planner: str, rng, deadline):
    """One planner run: (sampled path or None, failure)."""
    from ompl import base as ob
    goals = goal_samples(world, rng, deadline)
    if not goals:
        return None, "out of time: no valid inverse-kinematics goal pose found within the budget"
    space, ss = _ompl_setup(world, planner)
    ss.setStartState(_state(space, world.pb.start))
    goal = ob.GoalStates(ss.getSpaceInformation())
    for g in goals:
        goal.addState(_state(space, g))
    ss.setGoal(goal)
    left = deadline - time.perf_counter()
    if left <= 0 or not ss.solve(left) or not ss.haveExactSolutionPath():
        return None, "out of time: no path within the budget"
    path = ss.getSolutionPath()
    way = np.array([[path.getState(w)[i] for i in range(world.n)] for w in range(path.getStateCount())])
    return sampled(way), ""


def lbcs_scenario(pb, t_final: float = 200.0):
    """The problem as a scenario file says it (issue 26's keys): the chain with ``angle_limits``
    [-pi, pi] per joint and ``self_collision``, the polygons and walls as ``[[obstacles]]``, the
    box as ``[workspace] bounds``, the target a disk of the goal tolerance at the goal point (of
    horn: the goal state's end effector), barrier weights 1e-4 (the polygons' scale: a gap of
    ~0.1), the geometric terms' default range. -> Scenario."""
    from ..scenario.schema import Arm, Control, Landmark, Polygon, Scenario, Simulation, Wall, Workspace
    beta = 1e-4
    limits = tuple((-math.pi, math.pi) for _ in range(pb.n))
    arm = Arm(base=tuple(map(float, pb.base)), lengths=tuple(map(float, pb.lengths)),
              initial_angles=tuple(map(float, pb.start)), angle_limits=limits, self_collision=pb.self_collision)
    goal = pb.goal if pb.goal_angles is None else World(pb).end_effector(pb.goal_angles)
    return Scenario(arm=arm, landmarks=(), target=Landmark(tuple(map(float, goal)), pb.goal_tolerance, 0.5),
                    control=Control(xi=1.0, gain=0.5, tau=1e-6, switching="reach"),
                    simulation=Simulation(t_final=t_final),
                    polygons=tuple(Polygon(tuple(map(tuple, v.tolist())), beta=beta) for v in pb.polygons),
                    walls=tuple(Wall(tuple(map(tuple, w.tolist())), beta=beta) for w in pb.segments),
                    workspace=None if pb.bounds is None else Workspace(tuple(map(tuple, pb.bounds.tolist())),
                                                                         beta=beta))


def _context(name, sc, budget_s):
    """The comparison's context of the problem as a scenario, from its own start (its arm's
    geometry has the problem's shapes: :class:`armnav.comparison.geometry.Shapes`, the same rules
    as OMPL's, their distances for the barriers and the repulsion)."""
    from .harness import prepare
    return prepare(sc, methods=[name], budget_s=budget_s, given=[(0, sc.arm.initial_state)])[0]


def compare_problem(name: str, n: int, *, runs: int = DEFAULT_RUNS, seed: int = 0, methods=None,
                    budget_s: float = DEFAULT_BUDGET_S, progress=None) -> PlanarComparison:
    """Every method ``runs`` times on OMPL's problem ``name`` with n links (see the module)."""
    from ..scenario.ompl_problems import problem
    pb = problem(name, n)
    checks.integer("runs", runs, 1)
    checks.integer("seed", seed, 0)
    budget_s = checks.positive("budget_s", budget_s)
    names = list(METHODS) if methods is None else ([m for m in methods.split(",") if m]
                                                   if isinstance(methods, str) else list(methods))
    for m in names:
        if m not in METHODS:
            raise ScenarioError(f"`methods` has unknown method {m!r} for OMPL's problems (known: {', '.join(METHODS)})")
    if any(m in SCENARIO_METHODS for m in names):
        sc = lbcs_scenario(pb)
    world = World(pb)
    if not world.valid(pb.start):
        raise ScenarioError(f"`problem` {name} with n = {n}: its start is not valid by OMPL's rules")
    from .harness import METHODS as STEPPED
    contexts = {m: _context(m, sc, budget_s) for m in names if m in SCENARIO_METHODS and m != "lbcs"}
    rows, summaries = [], {}
    for m in names:
        began = time.perf_counter()
        if m == "lbcs":
            from ..run.driver import simulate
            simulate(sc, t_final=1.0)            # compiles (once per installation) or loads the kernel
        elif m in SCENARIO_METHODS:
            ctx, method = contexts[m], STEPPED[m]
            method.setup(ctx)
        else:
            from .rrt import seed_ompl
            seed_ompl(seed)
        setup_s = time.perf_counter() - began
        mine = []
        for r in range(min(runs, REPEATS) if m in SCENARIO_METHODS else runs):
            rng = np.random.default_rng((seed, r))
            began = time.perf_counter()
            if m == "lbcs":
                res = simulate(sc, max_wall_s=budget_s)
                compute = time.perf_counter() - began
                q = res.angles
                ok, why = judge_path(world, q, task_space=True)
                if res.status != "reached":
                    ok, why = False, f"{res.status}: {res.message}"
                length = _end_effector_length(world, q)
            elif m in SCENARIO_METHODS:
                ctx.row_seed = (seed, r)
                out = method.run(ctx, np.array(pb.start, float), began + budget_s)
                compute = time.perf_counter() - began
                ok, why = judge_path(world, out.q, task_space=True)
                if out.failure:
                    ok, why = False, out.failure
                length = _end_effector_length(world, out.q)
            else:
                q, why = run_planner(world, m, rng, began + budget_s)
                compute = time.perf_counter() - began
                ok, length = False, None
                if q is not None:
                    ok, why = judge_path(world, q)
                    length = _end_effector_length(world, q)
            row = PlanarRow(method=m, run=r, reached=ok, compute_s=compute, path_length=length if ok else None,
                            failure=why)
            mine.append(row)
            rows.append(row)
            if progress is not None:
                progress(m, r, row)
        solved = [x for x in mine if x.reached]
        summaries[m] = {"runs": len(mine), "solved": len(solved), "success_rate": len(solved) / len(mine),
                        "median_compute_s": float(np.median([x.compute_s for x in mine])),
                        "median_path_length": float(np.median([x.path_length for x in solved])) if solved else None,
                        "setup_s": setup_s, "failures": sorted({x.failure for x in mine if x.failure})}
    settings = {"problem": name, "n": n, "runs": runs, "seed": seed, "budget_s": budget_s, "source": pb.source,
                "goal_tolerance": pb.goal_tolerance, "goal_states": GOAL_STATES, "resolution": RESOLUTION}
    return PlanarComparison(problem=name, n=n, rows=rows, settings=settings, methods=summaries)


def write(comparison: PlanarComparison, out, *, inputs=(), force: bool = False) -> list[str]:
    """compare.json and compare.csv into ``out``, staged and moved in together."""
    from ..present.output_folders import OutputFolder
    from ..support.files import json_text, write_text
    with OutputFolder(out, "compare", names=OUTPUTS, inputs=inputs, force=force) as folder:
        write_text(folder.path("compare.json"), json_text(comparison.summary()))
        write_text(folder.path("compare.csv"), comparison.csv_text())
        return folder.commit()
