"""`armnav compare --problem`: OMPL's planar problems against OMPL's RRT-Connect and KPIECE1 with
OMPL's validity rules (issue 26). The compiled checker is held to an independent one written here
(parametric segment intersection, winding-angle point-in-polygon: nothing of armnav's), and every
solved path is re-checked by it state by state."""

import json
import math

import numpy as np
import pytest

import armnav
from armnav.comparison import planar
from armnav.comparison.planar import World, compare_problem, goal_samples, run_planner
from armnav.scenario.ompl_problems import problem


def _intersect(a, b, c, d) -> bool:
    """Open segments (a, b) and (c, d) meet: a + s (b - a) = c + t (d - c), 0 < s, t < 1."""
    a, b, c, d = (np.asarray(x, float) for x in (a, b, c, d))
    m = np.array([b - a, c - d]).T
    if abs(np.linalg.det(m)) < 1e-15:
        return False
    s, t = np.linalg.solve(m, c - a)
    return 0 < s < 1 and 0 < t < 1


def _inside(p, poly) -> bool:
    """Winding angle of the polygon's vertices seen from p: 2 pi inside, 0 outside."""
    v = np.asarray(poly) - p
    ang = np.arctan2(v[:, 1], v[:, 0])
    turn = np.diff(np.append(ang, ang[0]))
    turn = (turn + np.pi) % (2 * np.pi) - np.pi
    return abs(turn.sum()) > np.pi


def independent_valid(pb, q) -> bool:
    heading = np.cumsum(q)
    pts = np.vstack([pb.base, pb.base + np.cumsum(pb.lengths[:, None] * np.c_[np.cos(heading), np.sin(heading)], 0)])
    if pb.bounds is not None:
        (x0, x1), (y0, y1) = pb.bounds
        if not all(x0 < x < x1 and y0 < y < y1 for x, y in pts[1:]):
            return False
    if any(_inside(p, poly) for p in pts[1:] for poly in pb.polygons):
        return False
    edges = [(v[k], v[(k + 1) % len(v)]) for v in pb.polygons for k in range(len(v))] + [tuple(s) for s in pb.segments]
    links = list(zip(pts[:-1], pts[1:]))
    if any(_intersect(a, b, c, d) for a, b in links for c, d in edges):
        return False
    return not any(_intersect(*links[i], *links[j]) for i in range(len(links)) for j in range(i + 2, len(links)))


@pytest.mark.parametrize("name, n", [("corridor", 10), ("constricted", 10), ("horn", 10), ("corridor", 20)])
def test_the_compiled_checker_is_ompls_rules_by_an_independent_test(name, n):
    pb = problem(name, n)
    world = World(pb)
    rng = np.random.default_rng(1)
    verdicts = []
    for k in range(400):   # around the start and around goal poses: both verdicts, many of each kind
        spread = [0.05, 0.3, 1.5][k % 3]
        q = (pb.start if k % 2 else rng.uniform(-1, 1, n) * math.pi / math.sqrt(n)) + rng.uniform(-spread, spread, n)
        q = np.clip(q, -math.pi, math.pi)
        mine = world.valid(q)
        assert mine == independent_valid(pb, q), q.tolist()
        assert mine == world.valid_reference(q)
        verdicts.append(mine)
    assert 10 < sum(verdicts) < 390


def test_goal_samples_are_valid_and_within_ompls_tolerance():
    world = World(problem("constricted", 10))
    goals = goal_samples(world, np.random.default_rng(0), deadline=float("inf"))
    assert len(goals) == planar.GOAL_STATES
    for g in goals:
        assert independent_valid(world.pb, g) and np.hypot(*(world.end_effector(g) - world.pb.goal)) <= 1e-3


@pytest.mark.parametrize("planner", ["rrt-connect", "kpiece1"])
def test_a_solved_path_is_valid_at_every_sample_by_the_independent_test(planner):
    import time
    world = World(problem("corridor", 10))
    path, why = run_planner(world, planner, np.random.default_rng(0), time.perf_counter() + 20.0)
    assert path is not None, why
    assert np.max(np.abs(np.diff(path, axis=0))) <= planar.SAMPLE_STEP + 1e-12
    bad = [k for k, q in enumerate(path) if not independent_valid(world.pb, q)]
    ok, failure = planar.judge_path(world, path)
    assert ok == (not bad) and (ok or failure.startswith("invalid state at sample"))
    assert np.allclose(path[0], world.pb.start) and world.at_goal(path[-1])


def test_cli_compare_problem_end_to_end(tmp_path, capsys):
    from armnav.cli.commands import main
    out = tmp_path / "c"
    assert main(["compare", "--problem", "corridor", "--n", "10", "--runs", "2", "--budget-s", "10",
                 "--methods", "rrt-connect,kpiece1", "--out", str(out)]) == 0
    summary = json.loads((out / "compare.json").read_text())
    assert summary["settings"]["problem"] == "corridor" and summary["settings"]["n"] == 10
    assert summary["methods"]["rrt-connect"]["solved"] >= 1        # OMPL solves it in well under a second
    rows = (out / "compare.csv").read_text().splitlines()
    assert rows[0] == "method,run,reached,compute_s,path_length,failure" and len(rows) == 5
    assert "| `rrt-connect` |" in capsys.readouterr().out


def test_problem_options_are_refused_in_one_line(capsys):
    from armnav.cli.commands import main
    assert main(["compare", "--problem", "horn", "--poses-from", "x.csv"]) == 2
    assert "`--problem` horn: --poses-from applies to a scenario's comparison" in capsys.readouterr().err
    with pytest.raises(armnav.ScenarioError, match=r"^`methods` has unknown method 'astar'"):
        compare_problem("corridor", 10, methods="astar")
    with pytest.raises(armnav.ScenarioError, match=r"^`n` must be >= 3 for OMPL's constricted"):
        compare_problem("constricted", 2)


@pytest.mark.parametrize("name", ["corridor", "constricted"])
def test_the_baselines_shapes_are_ompls_rules_with_exact_gradients(name):
    """comparison.geometry.Shapes (what cbf-qp and potential-field keep, and the judge of scenario
    comparisons checks) against the independent checker, and its pair gradients against central
    differences."""
    from armnav.comparison.geometry import Arm
    turned = problem(name, 10)
    sc = planar.lbcs_scenario(turned)       # the problem as a scenario file (issue 26's keys)
    arm = Arm(sc)
    shapes = arm.shapes
    rng = np.random.default_rng(2)
    verdicts = []
    for k in range(300):
        q = turned.start + rng.uniform(-1, 1, 10) * [0.05, 0.3, 1.0][k % 3]
        mine = shapes.clearance(arm.points(q)) > 0
        assert mine == independent_valid(turned, q), q.tolist()
        verdicts.append(mine)
    assert 10 < sum(verdicts) < 290
    q, h = turned.start + rng.uniform(-0.2, 0.2, 10), 1e-7
    d, r, g = shapes.pairs(arm, arm.points(q))
    fd = np.array([(shapes.pairs(arm, arm.points(q + h * e))[0] - shapes.pairs(arm, arm.points(q - h * e))[0]) / (2 * h)
                   for e in np.eye(10)]).T
    assert len(d) > 100 and np.max(np.abs(fd - g)) < 1e-6


def test_the_cbf_qp_keeps_ompls_rules_on_the_corridor_and_stops_outside_it():
    """The reactive baseline with the problem's shapes as constraints never breaks OMPL's rules;
    it stalls at the passage (a link held at a block) instead of entering it."""
    c = compare_problem("corridor", 10, runs=1, methods="cbf-qp", budget_s=8.0)
    (row,) = c.rows
    assert not row.reached and not row.failure.startswith("invalid state"), row.failure


def test_without_the_shapes_constraints_the_cbf_qp_breaks_the_rules(monkeypatch):
    """The control experiment of the test above (the stepping loop and the judge keep their own check)."""
    from armnav.comparison import geometry
    monkeypatch.setattr(geometry.Shapes, "pairs", lambda self, arm, pts: (np.zeros(0), np.zeros(0), np.zeros((0, 10))))
    (row,) = compare_problem("corridor", 10, runs=1, methods="cbf-qp", budget_s=8.0).rows
    assert row.failure.startswith("invalid state"), row.failure


def _with_polygon():
    """test_compare's small arm with a square over the swing from the landmark to the target."""
    import warnings
    d = {"arm": {"base": [0.0, 0.0], "lengths": [1.0, 1.0, 1.0], "initial_angles": [1.2, -0.6, -0.6],
                 "link1_limit": 0.3, "joint_max": 2.6},
         "landmarks": [{"center": [1.5, 1.5], "radius": 0.25, "eta": 0.05}],
         "target": {"center": [-1.2, 1.9], "radius": 0.25, "eta": 0.06},
         "control": {"xi": 0.001, "gain": 50.0, "tau": 1e-5, "max_joint_speed": 1.0},
         "simulation": {"t_final": 30.0},
         "obstacles": [{"polygon": [[0.1, 2.55], [0.5, 2.55], [0.5, 2.95], [0.1, 2.95]], "beta": 0.01}]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", armnav.OrderingWarning)
        return armnav.from_dict(d)


@pytest.mark.parametrize("method", ["rrt-connect", "cbf-qp", "potential-field"])
def test_a_scenarios_polygon_is_kept_by_every_baseline(method, tmp_path):
    from armnav.comparison import compare
    sc = _with_polygon()
    c = compare(sc, methods=[method], poses=2, seed=0, budget_s=10.0)
    for row in c.rows:
        assert row.min_clearance is not None and "contact" not in row.failure
        if row.reached:
            assert row.min_clearance > 0


def test_the_judge_sees_a_link_across_a_polygon():
    from armnav.comparison.harness import prepare
    from armnav.comparison.judge import replay
    from armnav.comparison.method import Run
    ctx, _, _ = prepare(_with_polygon(), poses=1, methods=["cbf-qp"])
    start = np.array([1.2, -0.6, -0.6])
    through = np.array([1.3, 0.3, -0.03])       # link 2 ends at (0.24, 1.96): link 3 heads up through the square
    pts = ctx.geometry.arms[0].points(through)
    assert any(_intersect(a, b, c, d) for a, b in zip(pts[:-1], pts[1:])
               for c, d in [((0.1, 2.55), (0.5, 2.55)), ((0.5, 2.55), (0.5, 2.95))])   # independently
    facts = replay(ctx, Run(np.array([0.0, 1.0]), np.array([start, through])))
    assert facts["failure"].startswith("contact: a link touched a polygon, a wall, the box's side or another of its "
                                       "links at t = 1")
    assert facts["min_clearance"] <= 0
