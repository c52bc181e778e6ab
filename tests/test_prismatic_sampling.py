"""Random poses, sweeps and tunes of arms with prismatic joints (MATH.md section 10)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import armnav
from armnav.scenario import sampling
from armnav.support.errors import ScenarioError

EXAMPLE = Path(__file__).parents[1] / "examples" / "prismatic.toml"


def _mixed():
    """A 4-link arm whose joints 2 and 4 telescope (fixed angles 0.4 and -0.3)."""
    sc = armnav.paper_example(t_final=1.0)
    arm = armnav.Arm(base=sc.arm.base, lengths=(6.0, 4.0, 6.0, 6.0), initial_angles=(1.2, 0.4, -0.5, -0.3),
                     link1_limit=sc.arm.link1_limit, joint_max=2.5,
                     joint_types=("revolute", "prismatic", "revolute", "prismatic"),
                     length_limits=((2.0, 8.0), (2.0, 9.0)))
    return sc.replace(arm=arm)


def test_random_poses_draw_lengths_inside_their_inset_limits_and_keep_fixed_angles():
    sc = _mixed()
    poses = np.array(sampling.random_poses(sc, 400, 3, inset=0.1, length_inset=0.1))
    box = armnav.scenario.schema.state_box(sc.arm)
    width = box[:, 1] - box[:, 0]
    inset = np.array([0.1, 0.1 * width[1], 0.1, 0.1 * width[3]])
    assert np.all(poses >= box[:, 0] + inset) and np.all(poses <= box[:, 1] - inset)
    # uniform: the lengths spread over their whole inset range, not stuck at the initial length
    for j in (1, 3):
        lo, hi = box[j] + np.array([inset[j], -inset[j]])
        assert np.min(poses[:, j]) < lo + 0.1 * (hi - lo) and np.max(poses[:, j]) > hi - 0.1 * (hi - lo)
        assert abs(np.mean(poses[:, j]) - (lo + hi) / 2) < 0.1 * (hi - lo)
    # a pose puts its lengths into the arm, its fixed angles stay
    run = sampling.with_values(sc, sampling.pose_values(poses[0], sc))
    assert run.arm.lengths[1] == poses[0, 1] and run.arm.lengths[3] == poses[0, 3]
    assert run.arm.initial_angles[1] == 0.4 and run.arm.initial_angles[3] == -0.3
    assert run.arm.initial_angles[0] == poses[0, 0] and run.arm.lengths[0] == 6.0
    np.testing.assert_array_equal(run.arm.initial_state, poses[0])


def test_sweep_columns_of_a_mixed_arm_name_lengths():
    sc = _mixed()
    spec = sampling.SweepSpec(samples=5, seed=1, vary=("initial_angles", "gain"), ranges={"gain": [0.01, 0.1]})
    assert sampling.columns(sc, spec.vary) == ["phi_1", "l_2", "phi_3", "l_4", "gain"]
    draws = sampling.draw(sc, spec)
    assert all(set(v) == {"phi_1", "l_2", "phi_3", "l_4", "gain"} for v, _ in draws)
    assert all(run.arm.lengths[3] == v["l_4"] and run.control.gain == v["gain"] for v, run in draws)


@pytest.mark.parametrize("value", [0.5, 0.7, -0.1])
def test_a_length_inset_leaving_no_room_is_one_line(value):
    with pytest.raises(ScenarioError, match="`sweep.length_inset`") as err:
        sampling.SweepSpec(length_inset=value)
    assert "\n" not in str(err.value)


def test_all_revolute_draws_do_not_change_with_a_length_inset():
    sc = armnav.paper_example()
    a = sampling.random_poses(sc, 5, 7)
    b = sampling.random_poses(sc, 5, 7, length_inset=0.3)
    assert a == b


def test_armnav_sweep_and_tune_run_a_mixed_arm(tmp_path):
    import json
    from armnav.cli.commands import main
    out = tmp_path / "sweep"
    assert main(["sweep", str(EXAMPLE), "--samples", "3", "--workers", "1", "--t-final", "0.3", "--no-plots",
                 "--out", str(out)]) == 0
    rows = (out / "sweep.csv").read_text().splitlines()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 3 and summary["columns"][-1] == "l_6"
    header = rows[0].split(",")
    assert header[1:8] == [f"phi_{i}" for i in range(1, 6)] + ["l_6", "status"]
    lengths = [float(r.split(",")[6]) for r in rows[1:]]
    assert len(lengths) == 3 and all(2.0 + 0.05 * 7 <= v <= 9.0 - 0.05 * 7 for v in lengths)
    assert all(r.split(",")[7] != "error" for r in rows[1:])


def test_tune_scores_random_poses_of_a_mixed_arm():
    from armnav.studies import tune as tune_mod
    from armnav.scenario.tune_table import TuneSpec
    sc = _mixed()
    spec = TuneSpec(trials=1, poses=3, eval_poses=2, seed=4, ranges={"gain": [0.01, 0.1]})
    t = tune_mod._Tuning(sc, spec)
    assert t.poses[0] == sc.arm.initial_state and len(t.poses) == 3
    runs = t.runs({"gain": 0.05}, t.poses)
    box = armnav.scenario.schema.state_box(sc.arm)
    for pose, run in zip(t.poses[1:], runs[1:]):
        np.testing.assert_array_equal(run.arm.initial_state, pose)
        assert box[1, 0] < run.arm.lengths[1] < box[1, 1] and run.arm.initial_angles[1] == 0.4


def test_one_joints_gain_is_a_sweep_and_tune_variable():
    from armnav.scenario.tune_table import TuneSpec
    sc = _mixed()
    spec = sampling.SweepSpec(samples=4, seed=3, vary=("gain", "gain_4"), ranges={"gain": [0.01, 0.1],
                                                                                 "gain_4": [0.5, 2.0]})
    assert sampling.columns(sc, spec.vary) == ["gain", "gain_4"]
    for v, run in sampling.draw(sc, spec):
        assert 0.5 <= v["gain_4"] <= 2.0
        assert run.control.gain == (v["gain"],) * 3 + (v["gain_4"],)
    with pytest.raises(ScenarioError, match="gain_5"):
        sampling.SweepSpec(vary=("gain_5",), ranges={"gain_5": [0.1, 1.0]}).check(sc)
    assert "gain_4" not in TuneSpec().space(sc)
    space = TuneSpec(ranges={"gain_4": [0.5, 2.0]}).space(sc)
    assert space["gain_4"] == (0.5, 2.0) and "gain" in space
    from armnav.studies.tune import start_params
    assert "gain_4" not in start_params(sc) and start_params(sc, space)["gain_4"] == sc.control.gain


def test_tune_poses_keep_a_short_stroke_clear_of_min_margin():
    from armnav.studies.tune import tune_length_inset
    sc = _mixed()
    short = sc.replace(arm=dataclasses.replace(sc.arm, length_limits=((3.9, 4.3), (2.0, 9.0))))
    assert tune_length_inset(sc, 0.05) == sampling.DEFAULT_LENGTH_INSET
    f = tune_length_inset(short, 0.05)
    assert f == pytest.approx(0.05 / 0.4)
    poses = np.array(sampling.random_poses(short, 50, 1, 0.05, length_inset=f))
    assert np.all(poses[:, 1] >= 3.9 + 0.05 - 1e-12) and np.all(poses[:, 1] <= 4.3 - 0.05 + 1e-12)
    assert tune_length_inset(armnav.paper_example(), 0.3) == sampling.DEFAULT_LENGTH_INSET
