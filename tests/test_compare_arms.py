"""`armnav compare` on several arms (issue 25): every method in the compound joint space, the
arm-to-arm constraints kept (and seen to matter), a one-arm [[arms]] file giving the [arm] file's
rows, and one-line refusals."""

import math
import warnings

import numpy as np
import pytest

import armnav
from armnav.comparison import compare, judge
from armnav.comparison.harness import prepare
from armnav.comparison.method import Run


def _arm(base, angles, target, landmarks=()):
    return {"base": list(base), "lengths": [1.0, 1.0], "initial_angles": list(angles), "link1_limit": 0.2,
            "joint_max": 2.8, "link_radius": 0.05, "gain": 20.0, "landmarks": list(landmarks),
            "target": {"center": list(target), "radius": 0.2, "eta": 0.05}}


def two_arms(target2=(2.2, 1.6), t_final=10.0, landmarks2=()):
    """Arm 1 stands up at x = 0 (its target where its end effector starts: it stays); arm 2, based
    at x = 1.5, swings to ``target2``. The default target is on arm 2's own side; one left of
    x = 0 is reachable only through arm 1's links."""
    d = {"arms": [_arm((0.0, 0.0), (math.pi / 2, 0.0), (0.0, 2.0)),
                  _arm((1.5, 0.0), (0.4, 0.3), target2, landmarks2)],
         "control": {"xi": 0.001, "tau": 1e-5, "max_joint_speed": 1.0, "switching": "reach", "arm_beta": 0.01},
         "simulation": {"t_final": t_final}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", armnav.OrderingWarning)
        return armnav.from_dict(d)


def blocked():
    """Arm 2's target across arm 1's links (from (1.5, 0) no pose left of x = 0 below y = 1.32 keeps
    clear of arm 1, standing on x = 0 up to y = 2)."""
    return two_arms(target2=(-0.35, 0.6))


def own(tmp_path, sc):
    path = tmp_path / "own.csv"
    q = [v for a in sc.arms for v in a.arm.initial_state]
    path.write_text("method,pose," + ",".join(f"q{i + 1}" for i in range(len(q))) + "\n"
                    + "lbcs,0," + ",".join(map(repr, q)) + "\n")
    return path


@pytest.mark.parametrize("method", ["lbcs", "lbcs-plan", "rrt-connect", "cbf-qp", "potential-field"])
def test_each_method_takes_two_arms_to_their_targets(method, tmp_path):
    sc = two_arms()
    c = compare(sc, methods=[method], poses_from=own(tmp_path, sc), budget_s=20.0)
    (row,) = c.rows
    assert row.reached, row.failure
    assert row.min_clearance > 0 and len(row.q) == 4 and c.settings["n_arms"] == 2


@pytest.mark.parametrize("method", ["rrt-connect", "cbf-qp", "potential-field"])
def test_each_baseline_keeps_the_arms_apart_when_the_target_is_behind_the_other_arm(method, tmp_path):
    sc = blocked()
    c = compare(sc, methods=[method], poses_from=own(tmp_path, sc), budget_s=5.0)
    (row,) = c.rows
    assert not row.reached and row.failure
    assert row.min_clearance > 0 and "contact" not in row.failure   # it stops at arm 1, never through it
    if method == "rrt-connect":   # no goal pose clear of arm 1, or none it can get to
        assert row.failure.startswith(("no inverse-kinematics pose found inside the disks of arm 1's target and "
                                       "arm 2's target", "planner out of time: no path to arm 1's target and "
                                       "arm 2's target"))


@pytest.mark.parametrize("method", ["cbf-qp", "potential-field"])
def test_without_the_pair_terms_the_controllers_run_into_the_other_arm(method, tmp_path, monkeypatch):
    """The control experiment of the test above: the pair constraints are what keeps them apart
    (the loop's and the judge's contact test are their own, not the methods')."""
    from armnav.comparison import geometry
    monkeypatch.setattr(geometry.Arms, "pair_gaps", lambda self, pts: [])
    sc = blocked()
    c = compare(sc, methods=[method], poses_from=own(tmp_path, sc), budget_s=5.0)
    (row,) = c.rows
    assert row.failure.startswith("contact: two arms came within r_a + r_b") and row.min_clearance <= 0


def test_the_judge_sees_two_arms_cross():
    sc = two_arms()
    ctx, _, _ = prepare(sc, poses=1, seed=0, methods=["potential-field"])
    start = np.array([math.pi / 2, 0.0, 0.4, 0.3])
    # arm 2's second link through arm 1's first, every end point more than 0.1 from the other arm
    across = np.array([math.pi / 2, 0.0, 2.5, 0.3])
    assert ctx.geometry.valid(start) and not ctx.geometry.valid(across)
    facts = judge.replay(ctx, Run(np.array([0.0, 1.0]), np.array([start, across])))
    assert not facts["reached"] and facts["failure"].startswith("contact: two arms came within r_a + r_b at t = 1")
    assert facts["min_clearance"] < 0


def test_pair_gradients_are_the_point_jacobians():
    sc = two_arms()
    ctx, _, _ = prepare(sc, poses=1, seed=0, methods=["cbf-qp"])
    geo = ctx.geometry
    pts = geo.points(np.array([1.1, 0.4, 1.9, -0.5]))
    for a, b, q, e, d, r in geo.pair_gaps(pts):
        which = np.nonzero(np.ones_like(d, bool))
        rows = geo.pair_grads(pts, a, b, q, e, which)
        for m, (i, k) in enumerate(zip(*which)):
            # by finite differences of the closest-point gap held at its fraction along the link
            frac = np.linalg.norm(q[i, k] - pts[a][i]) / np.linalg.norm(pts[a][i + 1] - pts[a][i])
            def gap(x):
                p = geo.points(x)
                return float(e[i, k] @ ((1 - frac) * p[a][i] + frac * p[a][i + 1] - p[b][k]))
            x0, h = np.array([1.1, 0.4, 1.9, -0.5]), 1e-6
            fd = [(gap(x0 + h * np.eye(4)[j]) - gap(x0 - h * np.eye(4)[j])) / (2 * h) for j in range(4)]
            assert np.allclose(rows[m], fd, atol=1e-7), (a, b, i, k)


def test_a_one_arm_arms_file_gives_the_arm_files_rows(tmp_path):
    from armnav.scenario.arms import ArmsScenario
    from test_compare import small
    one = small()
    k1 = ArmsScenario(arms=(one,), link_radii=(0.0,))
    rows = []
    for sc in (one, k1):
        c = compare(sc, poses=2, seed=3, methods=["lbcs", "cbf-qp", "potential-field"], t_final=20.0)
        rows.append([{k: v for k, v in vars(r).items() if k != "compute_s"} for r in c.rows])
    assert rows[0] == rows[1] and len(rows[0]) == 6


def test_several_arms_take_every_method_and_refuse_a_list_speed_in_one_line():
    with pytest.raises(armnav.ScenarioError, match=r"^`max_joint_speed` must be one number"):
        prepare(two_arms(), methods=["cbf-qp"], max_joint_speed=[1.0, 1.0])
    ctx, names, drawn = prepare(two_arms(), poses=3, seed=0)
    assert set(names) == set(armnav.comparison.METHODS) and len(drawn) == 3 and all(len(q) == 4 for _, q in drawn)


def test_lbcs_plan_counts_each_arms_own_landmarks(tmp_path):
    """A landmark on arm 2's way and none on arm 1's: the row counts arm 2's one landmark, not the
    escape landmarks a plan may add, nor the targets."""
    sc = two_arms(landmarks2=[{"center": [2.8, 1.4], "radius": 0.25, "eta": 0.05}])
    c = compare(sc, methods=["lbcs-plan", "lbcs"], poses_from=own(tmp_path, sc), budget_s=20.0)
    assert sorted((r.method, r.reached, r.landmarks_visited) for r in c.rows) == [("lbcs", True, 1), ("lbcs-plan", True, 1)]


def test_cli_compare_takes_the_two_arm_example(tmp_path, capsys):
    from pathlib import Path
    from armnav.cli.commands import main
    example = Path(__file__).parents[1] / "examples" / "two_arms.toml"
    out = tmp_path / "c"
    assert main(["compare", str(example), "--methods", "potential-field", "--poses", "1", "--t-final", "5",
                 "--budget-s", "5", "--no-plots", "--out", str(out)]) == 0
    text = (out / "compare.csv").read_text()
    assert text.splitlines()[0].startswith("method,pose,q1,q2,q3,q4,q5,q6,reached")
    assert "[[arms]]" in (out / "scenario.toml").read_text()
