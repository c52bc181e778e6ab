"""`armnav plan` in polygon worlds (issue 26): OMPL's "constricted", where the reactive controller
stalls under the bar, is planned through a chain of waypoints along the end effector's workspace
route; the planned run is checked with OMPL's own validity rules. Trial counts are capped."""

import sys
from pathlib import Path

import numpy as np
import pytest

import armnav
from armnav.scenario.ompl_problems import problem
from armnav.studies import plan as planner
from armnav.studies.workspace_route import World, clearance, route, waypoints

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from plan_polygons import scenario, validity  # noqa: E402


def test_route_goes_round_the_bar_through_the_passage():
    """Constricted: the straight chain's tip lies under the bar, the goal above it; the route
    turns left of the bar (x < 0.5 + g = 0.7) and up through the passage, never within pad."""
    pb = problem("constricted", 10)
    world = World(polygons=pb.polygons, bounds=pb.bounds)
    inside = lambda p: np.hypot(*(p - pb.base).T) < 0.97   # noqa: E731  the chain's reach
    path, grid = route(world, pb.points()[-1], pb.goal, region=pb.bounds, pad=0.03, cell=0.02, allowed=inside)
    assert path is not None
    assert np.all(clearance(world, path) > 0.03)
    wp = waypoints(grid, path)
    assert len(wp) >= 2 and np.allclose(wp[-1], pb.goal, atol=0.02)
    near = wp[(wp[:, 1] > 0.55) & (wp[:, 1] < 0.75)]          # about the bar's height (0.6 to 0.7)
    assert np.any(near[:, 1] < 0.6) and np.any(near[:, 1] > 0.7) and np.all(near[:, 0] < 0.7)
    # every straight piece between waypoints keeps clear too
    pts = np.vstack([path[:1], wp])
    for a, b in zip(pts[:-1], pts[1:]):
        s = a + np.linspace(0, 1, 50)[:, None] * (b - a)
        assert np.all(clearance(world, s) > 0.0)


def test_clearance_is_signed():
    world = World(polygons=(np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float),),
                  walls=np.array([[[3, 0], [3, 1]]], float), bounds=np.array([[-2, 5], [-2, 5]], float))
    d = clearance(world, np.array([[0.5, 0.5], [0.5, 1.5], [2.5, 0.5], [4.9, 4.9]]))
    assert np.allclose(d, [-0.5, 0.5, 0.5, 0.1])


@pytest.fixture(scope="module")
def constricted():
    pb = problem("constricted", 10)
    sc = scenario(pb)
    return pb, sc


@pytest.mark.slow
def test_plan_reaches_constricted_where_the_run_stalls(constricted):
    pb, sc = constricted
    run = armnav.simulate(sc)
    assert run.status != "reached"                                     # stalls under the bar
    assert np.hypot(*(run.final_end_effector - pb.goal)) > 0.2
    p = armnav.plan(sc, budget_s=600.0, max_trials=10, seed=0)
    assert p.reached, p.reason
    r = p.result
    assert r.status == "reached" and r.proof_ok and p.auto_landmarks
    assert np.hypot(*(r.final_end_effector - pb.goal)) <= pb.goal_tolerance   # OMPL's 1e-3
    valid = validity(pb)
    assert all(valid(q) for q in r.angles)                             # OMPL's rules, every sample
    world = World(polygons=pb.polygons, bounds=pb.bounds)
    assert np.all(clearance(world, np.array([lm.center for lm in p.auto_landmarks])) > 0)


@pytest.mark.slow
def test_without_the_workspace_route_the_same_trials_do_not_reach(constricted, monkeypatch):
    """The control: the disk-world candidates alone, in the same trial cap, do not get through."""
    pb, sc = constricted
    monkeypatch.setattr(planner, "ROUTE_PADS", ())
    p = armnav.plan(sc, budget_s=600.0, max_trials=10, seed=0)
    assert not p.reached
