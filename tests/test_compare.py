"""`armnav compare`: every baseline on a case it must solve and one it must fail, the files'
schema, LbCS rows against armnav.simulate, single-row reruns, and bad input before any work."""

import csv
import dataclasses
import json
import math
import os
import signal
import time
import warnings
from dataclasses import replace

import numpy as np
import pytest

import armnav
from armnav.comparison import compare
from armnav.comparison.harness import METHODS, prepare

BASELINES = ["rrt-connect", "cbf-qp", "potential-field"]


def small(obstacles=(), t_final=30.0):
    """A 3-link arm, one landmark, the target across (fast for every method)."""
    d = {"arm": {"base": [0.0, 0.0], "lengths": [1.0, 1.0, 1.0], "initial_angles": [1.2, -0.6, -0.6],
                 "link1_limit": 0.3, "joint_max": 2.6},
         "landmarks": [{"center": [1.5, 1.5], "radius": 0.25, "eta": 0.05}],
         "target": {"center": [-1.2, 1.9], "radius": 0.25, "eta": 0.06},
         "control": {"xi": 0.001, "gain": 50.0, "tau": 1e-5, "max_joint_speed": 1.0},
         "simulation": {"t_final": t_final}, "obstacles": list(obstacles)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", armnav.OrderingWarning)
        return armnav.from_dict(d)


def ring():
    """The target walled in by eight touching obstacles: no link can reach inside."""
    return small([{"center": [-1.2 + 0.75 * math.cos(a), 1.9 + 0.75 * math.sin(a)], "radius": 0.3}
                  for a in (2 * math.pi * k / 8 for k in range(8))])


def own_pose(tmp_path, sc):
    """A compare.csv holding only the scenario's own start pose (pose 0)."""
    path = tmp_path / "own.csv"
    q = sc.arm.initial_angles
    path.write_text("method,pose," + ",".join(f"q{i + 1}" for i in range(len(q))) + "\n"
                    + "lbcs,0," + ",".join(map(repr, q)) + "\n")
    return path


@pytest.mark.parametrize("method", ["lbcs", "lbcs-plan"] + BASELINES)
def test_each_method_solves_the_free_case(method, tmp_path):
    sc = small()
    out = tmp_path / "out" if method == "lbcs" else None   # the figure's code is the same for every method
    c = compare(sc, methods=[method], poses_from=own_pose(tmp_path, sc), out=out)
    (row,) = c.rows
    assert row.reached, row.failure
    if out is not None:
        assert (out / "compare.png").stat().st_size > 0      # a 100% rate draws its interval too
    assert row.failure == "" and 0 < row.time_to_target <= 30.0 and row.landmarks_visited == 1
    assert row.path_length > 0 and row.compute_s > 0


@pytest.mark.parametrize("method", ["rrt-connect", pytest.param("cbf-qp", marks=pytest.mark.slow), "potential-field"])
def test_each_baseline_fails_when_the_target_is_walled_in(method, tmp_path):
    sc = ring()
    c = compare(sc, methods=[method], poses_from=own_pose(tmp_path, sc), t_final=10.0)
    (row,) = c.rows
    assert not row.reached and row.failure and row.time_to_target is None
    if method == "rrt-connect":
        assert "inverse-kinematics" in row.failure      # no pose inside the disk is collision-free
    if method == "cbf-qp":
        assert row.min_clearance > 0                    # the barriers hold: it stalls, it does not hit


def test_an_infeasible_qp_and_a_raising_method_are_rows_that_say_so(tmp_path, monkeypatch):
    import qpsolvers
    sc = small()
    monkeypatch.setattr(qpsolvers, "solve_qp", lambda *a, **k: None)
    (row,) = compare(sc, methods=["cbf-qp"], poses_from=own_pose(tmp_path, sc)).rows
    assert not row.reached and row.failure == "QP infeasible at t = 0"
    field = METHODS["potential-field"]

    def broken(*a, **k):
        raise RuntimeError("boom")
    monkeypatch.setitem(METHODS, "potential-field", replace(field, run=broken))   # a method is a record
    (row,) = compare(sc, methods=["potential-field"], poses_from=own_pose(tmp_path, sc)).rows
    assert not row.reached and row.failure == "error: RuntimeError: boom"
    monkeypatch.setitem(METHODS, "potential-field", replace(field, setup=broken))
    c = compare(sc, methods=["lbcs", "potential-field"], poses_from=own_pose(tmp_path, sc))
    assert c.rows[0].reached and c.rows[1].failure == "set-up failed: RuntimeError: boom"


@pytest.mark.slow   # the plan searches for its whole budget
def test_lbcs_and_the_plan_fail_when_the_target_is_walled_in(tmp_path):
    sc = ring()
    c = compare(sc, methods=["lbcs", "lbcs-plan"], poses_from=own_pose(tmp_path, sc), t_final=10.0, budget_s=1.0)
    assert [r.reached for r in c.rows] == [False, False]
    assert c.rows[1].failure.startswith("no plan")


def test_rrt_connect_out_of_time_says_so(tmp_path):
    sc = small()
    c = compare(sc, methods=["rrt-connect"], poses_from=own_pose(tmp_path, sc), budget_s=1e-6)
    (row,) = c.rows
    assert not row.reached and ("out of time" in row.failure or "inverse-kinematics" in row.failure)


@pytest.mark.slow
def test_files_schema_and_lbcs_rows_equal_simulate(tmp_path):
    sc = small(t_final=15.0)
    out = tmp_path / "cmp"
    c = compare(sc, poses=3, seed=2, methods=["lbcs", "potential-field"], out=out)
    data = json.loads((out / "compare.json").read_text())
    assert set(data["methods"]) == {"lbcs", "potential-field"}
    for s in data["methods"].values():
        for key in ("runs", "reached", "success_rate", "wilson", "median_time_to_target", "median_compute_s",
                    "median_path_length", "min_clearance", "setup_s", "failures"):
            assert key in s, key
        assert s["runs"] == 3 and 0 <= s["wilson"][0] <= s["success_rate"] <= s["wilson"][1] <= 1
    assert data["settings"]["speed_limit_source"] == "scenario" and data["settings"]["t_final"] == 15.0
    with open(out / "compare.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6
    assert list(rows[0])[:5] == ["method", "pose", "q1", "q2", "q3"]
    for col in ("reached", "time_to_target", "compute_s", "min_clearance", "failure"):
        assert col in rows[0]
    assert (out / "compare.png").stat().st_size > 0 and (out / "scenario.toml").is_file()
    # the independent check: every LbCS row is what armnav.simulate says on that pose
    from armnav.scenario.sampling import pose_values, with_values
    compared = armnav.load_scenario(out / "scenario.toml")
    for row in (r for r in c.rows if r.method == "lbcs"):
        res = armnav.simulate(with_values(compared, pose_values(row.q)))
        assert row.reached == (res.status == "reached" and res.proof_ok)
        assert row.time_to_target == (res.time_to_target if row.reached else None)
        assert row.min_margin == res.min_margin
    # one row again on its own, from the file: the same pose, the same LbCS outcome
    again = compare(sc, methods=["lbcs"], poses_from=out / "compare.csv", pose=1)
    (one,) = again.rows
    first = next(r for r in c.rows if r.method == "lbcs" and r.pose == 1)
    assert one.q == first.q and one.reached == first.reached and one.time_to_target == first.time_to_target
    # the rerun cannot write over the file it reads
    with pytest.raises(OSError, match="--out"):
        compare(sc, methods=["lbcs"], poses_from=out / "compare.csv", pose=1, out=out)


@pytest.mark.slow
def test_lbcs_rows_are_simulate_at_the_common_limit_timed_limit():
    """No speed limit in the scenario: every method gets 1, LbCS too, timed "limit" (the same
    path at the limit, MATH.md section 8), and compare.json says so."""
    from armnav.scenario.sampling import pose_values, with_values
    paper = armnav.paper_example(t_final=80.0)
    c = compare(paper, poses=3, seed=4, methods=["lbcs", "potential-field"])
    assert c.settings["speed_limit_source"] == "default" and c.settings["max_joint_speed"] == 1.0
    assert c.settings["lbcs_max_joint_speed"] == 1.0 and c.settings["lbcs_timing"] == "limit"
    limited = paper.replace(control=replace(paper.control, max_joint_speed=1.0, timing="limit"))
    assert c.scenario == limited
    for row in (r for r in c.rows if r.method == "lbcs"):
        res = armnav.simulate(with_values(limited, pose_values(row.q)))
        assert row.reached == (res.status == "reached" and res.proof_ok)
        assert row.time_to_target == (res.time_to_target if row.reached else None)
        assert row.min_margin == res.min_margin
        assert res.max_joint_speed <= 1.0 * (1 + 1e-9)
    # a scenario's own timing is kept
    given = paper.replace(control=replace(paper.control, timing="gradient"))
    assert compare(given, poses=1, seed=4, methods=["lbcs"]).settings["lbcs_timing"] == "gradient"


def test_pose_k_is_the_kth_pose_of_the_draw():
    sc = small(t_final=2.0)
    all_ = prepare(sc, poses=4, seed=3)[2]
    one = prepare(sc, poses=4, seed=3, pose=2)[2]
    assert one == [all_[2]]


@pytest.mark.parametrize("kw, text", [
    ({"methods": ["lbcs", "astar"]}, "`methods` has unknown method 'astar'"),
    ({"methods": []}, "`methods` must be a non-empty list"),
    ({"methods": "lbcs,lbcs"}, "`methods` names a method twice"),
    ({"poses": 0}, "`poses` must be an integer >= 1, got 0"),
    ({"poses": 2.5}, "`poses` must be an integer >= 1"),
    ({"poses": 10**9}, "`poses` = 1000000000 is more runs than a comparison can finish"),
    ({"dt": 1e-9}, "`dt` = 1e-09 needs 3e+10 control periods"),
    ({"methods": [1]}, "`methods` must be a non-empty list of method names"),
    ({"seed": -1}, "`seed` must be an integer >= 0"),
    ({"pose": 7, "poses": 3}, "`pose` = 7 is not among the 3 poses"),
    ({"pose": -1}, "`pose` must be an integer >= 0"),
    ({"budget_s": 0}, "`budget_s` must be > 0"),
    ({"dt": float("nan")}, "`dt` must be"),
    ({"dt": 5.0}, "`dt` = 5.0 must be at most t_final / 10"),
    ({"t_final": -1.0}, "`t_final` must be > 0"),
    ({"max_joint_speed": 0.0}, "`max_joint_speed` must be > 0"),
])
def test_bad_input_is_one_line_naming_the_field(kw, text):
    with pytest.raises(armnav.ScenarioError) as exc:
        prepare(small(), **kw)
    assert text in str(exc.value) and "\n" not in str(exc.value)


def test_paper_rule_and_bad_poses_file_are_refused(tmp_path):
    from dataclasses import replace
    paper = armnav.paper_example()
    with pytest.raises(armnav.ScenarioError, match="`control.switching` must be \"reach\""):
        prepare(paper.replace(control=replace(paper.control, switching="paper")))
    bad = tmp_path / "bad.csv"
    bad.write_text("method,pose,q1,q2\nlbcs,0,1.0,0.1\n")
    with pytest.raises(armnav.ScenarioError, match="has no column 'q3'"):
        prepare(small(), poses_from=bad)
    bad.write_text("method,pose,q1,q2,q3\nlbcs,0,0.1,0.0,0.0\n")   # joint 1 below its limit
    with pytest.raises(armnav.ScenarioError, match="pose 0: `arm.initial_angles"):
        prepare(small(), poses_from=bad)


def test_a_missing_package_is_named_before_any_work(monkeypatch):
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ompl" else real(name, *a))
    with pytest.raises(armnav.ScenarioError, match="rrt-connect needs the package 'ompl'"):
        prepare(small(), methods=["rrt-connect"])
    prepare(small(), methods=["lbcs"])          # the others do not need it


def test_cli_compare_writes_the_files_and_rejects_bad_input(tmp_path, capsys):
    from armnav.cli.commands import main
    assert main(["compare", "--methods", "lbcs", "--poses", "0", "--out", str(tmp_path / "x")]) == 2
    assert "`poses` must be an integer >= 1" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    assert set(METHODS) == {"lbcs", "lbcs-plan", "rrt-connect", "cbf-qp", "potential-field"}
    assert armnav.compare is compare


def _prismatic():
    """examples/prismatic.toml (the Sec. VI arm, link 6 telescoping 2..9), short."""
    from pathlib import Path
    return armnav.load_scenario(Path(__file__).parents[1] / "examples" / "prismatic.toml")


def _own_state(tmp_path, sc):
    """A compare.csv holding the scenario's own start state (pose 0: link 6's length last)."""
    path = tmp_path / "own.csv"
    q = sc.arm.initial_state
    path.write_text("method,pose," + ",".join(f"q{i + 1}" for i in range(len(q))) + "\n"
                    + "lbcs,0," + ",".join(map(repr, q)) + "\n")
    return path


@pytest.mark.slow
@pytest.mark.parametrize("method", ["lbcs", "lbcs-plan"] + BASELINES)
def test_each_method_runs_on_a_prismatic_arm(method, tmp_path):
    """Every method works on a mixed arm (issue #18): its runs are judged on the chain with the
    telescoping link (the length stays inside 2..9, the end effector is the chain's), the
    baselines' speed limits hold per joint in that joint's unit (rad or length per unit time)."""
    sc = _prismatic()
    if method == "rrt-connect":
        # its goal poses must put X within half the radius of the centre, and no pose of this arm
        # comes nearer the target's centre than 0.3: a disk of radius 1 there
        sc = sc.replace(target=dataclasses.replace(sc.target, radius=1.0))
    c = compare(sc, methods=[method], poses_from=_own_state(tmp_path, sc), budget_s=60.0)
    (row,) = c.rows
    assert row.min_margin > 0 and row.path_length > 0, row.failure
    if method in ("lbcs-plan", "rrt-connect"):
        assert row.reached, row.failure
    if method != "lbcs":
        ctx, _, _ = prepare(sc, methods=[method], poses_from=_own_state(tmp_path, sc))
        # a revolute joint at the default 1 rad per unit time, link 6 at the same share of its stroke
        assert list(ctx.vmax[:5]) == [1.0] * 5 and ctx.vmax[5] == pytest.approx(7.0 / math.pi)
    from armnav.comparison.geometry import Arm
    arm = Arm(sc)
    q = np.array(sc.arm.initial_state)
    pts = arm.points(q)
    np.testing.assert_allclose(pts, sc.arm.chain.positions(q))
    # the point Jacobian of a point on the telescoping link: finite differences of that point
    # with its fraction along the link kept
    frac = 0.4
    def point(y):
        p = arm.points(y)
        return p[5] + frac * (p[6] - p[5])
    fd = np.array([(point(q + 1e-6 * e) - point(q - 1e-6 * e)) / 2e-6 for e in np.eye(6)]).T
    np.testing.assert_allclose(arm.point_jacobian(pts, 5, point(q)), fd, atol=1e-6)


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_an_interrupted_compare_keeps_its_finished_rows(tmp_path, capsys, monkeypatch, sig, code):
    """Issue 27: a signal during the third run writes the two finished rows (compare.csv, and
    compare.json with "interrupted": true), says so in one line, and exits 130/143."""
    from conftest import run_cli
    from armnav.comparison import harness
    lbcs = harness.METHODS["lbcs"]
    real, calls = lbcs.run, []

    def run(ctx, phi0, deadline):
        calls.append(1)
        if len(calls) == 3:
            os.kill(os.getpid(), sig)
            time.sleep(5)        # the handler raises here
            raise AssertionError("the signal did not stop the run")
        return real(ctx, phi0, deadline)
    monkeypatch.setitem(harness.METHODS, "lbcs", replace(lbcs, run=run))
    out = tmp_path / "cmp"
    code_, _, err = run_cli(["compare", "--out", str(out), "--poses", "4", "--methods", "lbcs", "--t-final", "2",
                             "--no-plots", "--no-progress"], capsys)
    assert code_ == code, err
    lines = [line for line in err.strip().splitlines() if "compiling" not in line]   # a first compile says so
    assert len(lines) == 1 and "kept the 2 finished rows" in lines[0] and "Traceback" not in err, err
    with open(out / "compare.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["method"], r["pose"]) for r in rows] == [("lbcs", "0"), ("lbcs", "1")]
    summary = json.loads((out / "compare.json").read_text())
    assert summary["interrupted"] is True and summary["methods"]["lbcs"]["runs"] == 2
    assert not list(out.glob(".armnav-stage-*")) and not (out / ".armnav.lock").exists()


def test_a_poses_file_without_rows_says_so(tmp_path):
    """Issue 27: a compare.csv holding its header alone said "has no column 'pose'"."""
    bad = tmp_path / "head.csv"
    for text in ("method,pose,q1,q2,q3\n", "method,pose,q1,q2,q3\n\n", ""):
        bad.write_text(text)
        with pytest.raises(armnav.ScenarioError, match=r"`poses_from` .*head.csv' has no rows$"):
            prepare(small(), poses_from=bad)


def _edge_case():
    """A 2-link arm whose joint-1 limit (phi_1 > 0.3) keeps the target's centre out of reach,
    while part of the disk (the closest reachable point is ~0.06 from the centre) is in reach."""
    from armnav.scenario.schema import Arm, Control, Landmark, Scenario, Simulation
    arm = Arm(base=(0.0, 0.0), lengths=(1.0, 1.0), initial_angles=(1.5, 0.5), link1_limit=0.3, joint_max=2.5)
    return lambda c, r: Scenario(arm=arm, landmarks=(), target=Landmark(c, r, 0.1),
                                 control=Control(xi=0.01, gain=0.05, tau=1e-4), simulation=Simulation(t_final=10))


def test_rrt_inverse_kinematics_takes_the_whole_target_disk():
    """Issue 27: the IK accepted only half the radius and said "no pose found" where poses exist."""
    from armnav.comparison.geometry import Arm as Geometry
    make = _edge_case()
    centre, radius = np.array([1.97, 0.0]), 0.1
    g = Geometry(make(tuple(centre), radius))
    # the closest reachable point, by brute force over D: between r/2 and r from the centre
    rng = np.random.default_rng(0)
    phis = rng.uniform(g.box[:, 0] + 1e-3, g.box[:, 1] - 1e-3, (200_000, 2))
    closest = float(np.min(np.hypot(*(g.end_effector_many(phis) - centre).T)))
    assert 0.5 * radius < closest < 0.7 * radius
    for seed in range(5):
        q = g.ik(centre, radius, [], np.random.default_rng(seed))
        assert q is not None and g.valid(q), seed
        assert np.hypot(*(g.end_effector(q) - centre)) < min(radius, closest + 0.01)
    # where no pose reaches the disk (radius below the closest approach) there is none
    small_disk = Geometry(make(tuple(centre), 0.05))
    assert small_disk.ik(centre, 0.05, [], np.random.default_rng(0)) is None
