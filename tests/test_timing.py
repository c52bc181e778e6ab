"""Timing "limit" (issue 28, MATH.md section 8): eq. (12)'s velocity scaled by one factor
min(S, min_i vmax_i / |v_i|) so the fastest joint runs at its limit.

Checks: the path is the gradient run's (end-effector points compared at equal arc length),
the fastest joint is at the limit, the proof checks hold, stalls are found where the gradient
run finds them, every integrator and several arms run it, the Controller commands it, and bad
input names the field before any work.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import armnav
from armnav.support.errors import ScenarioError
from armnav.core.kinematics import joint_positions
from armnav.run.model import Model
from armnav.core.speed_limit import LIMIT_CAP, timing_factor

ROOT = Path(__file__).resolve().parents[1]
LIMIT = 1.0   # rad per unit time
TIGHT = dict(rtol=1e-10, atol=1e-12)


def _limit(sc, timing="limit", speed=LIMIT):
    return sc.replace(control=replace(sc.control, timing=timing, max_joint_speed=speed))


def _path(result, t_end, per_step=16):
    """End-effector points on a grid that subdivides every integrator step up to t_end."""
    t = result.t[result.t <= t_end]
    ts = (t[:-1, None] + np.diff(t)[:, None] * np.linspace(0, 1, per_step, endpoint=False)).ravel()
    ts = np.append(ts, t_end)
    arm = result.scenario.arm
    return joint_positions(np.array(arm.base), np.array(arm.lengths), result.at(ts))[:, -1]


def _by_arc_length(points, s):
    """The polyline's points at arc lengths s (linear between its vertices)."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    return arc[-1], np.column_stack([np.interp(s, arc, points[:, k]) for k in range(2)])


def path_gap(a, b, n=4000):
    """(largest distance between the two paths' points at equal arc length, relative
    difference of their lengths), both paths (k, 2)."""
    la, _ = _by_arc_length(a, [0.0])
    lb, _ = _by_arc_length(b, [0.0])
    s = np.linspace(0.0, min(la, lb), n)
    return float(np.max(np.linalg.norm(_by_arc_length(a, s)[1] - _by_arc_length(b, s)[1], axis=1))), \
        abs(la - lb) / max(la, lb), max(la, lb)


@pytest.fixture(scope="module")
def pair(paper):
    """The paper's example (rule reach) timed "gradient" (unlimited) and "limit"."""
    return armnav.simulate(paper), armnav.simulate(_limit(paper))


SETTINGS = {"paper": armnav.paper_example,
            "obstacle": lambda: armnav.load_scenario(ROOT / "examples" / "obstacle.toml"),
            "long": lambda: armnav.long_arm(12)}


@pytest.mark.parametrize("setting", ["paper", pytest.param("obstacle", marks=pytest.mark.slow),
                                     pytest.param("long", marks=pytest.mark.slow)])
def test_the_path_is_the_gradient_path_at_equal_arc_length(pair, setting):
    """Issue 28's three settings, each from its own pose: end-effector points at equal arc length
    within 1e-6 of the path's length (measured: 3e-8 .. 5e-8 at rtol 1e-10, 4e-7 at the default
    tolerance; the paper's at the default, the others at rtol 1e-10)."""
    sc = SETTINGS[setting]()
    grad, lim = pair if setting == "paper" else (armnav.simulate(sc, **TIGHT), armnav.simulate(_limit(sc), **TIGHT))
    assert grad.status == lim.status == "reached"
    assert lim.time_to_target < grad.time_to_target / 20
    a = _path(grad, grad.time_to_target)
    b = _path(lim, lim.time_to_target)
    gap, length_gap, length = path_gap(a, b)
    assert gap <= 1e-6 * length, (gap, length)
    assert length_gap <= 1e-6
    # ... and a path that is not the same fails it: the gradient path 1% of its time short
    short = _path(grad, 0.99 * grad.time_to_target)
    assert path_gap(a, short)[0] > 1e-6 * length or path_gap(a, short)[1] > 1e-6
    # the same switch points
    for ta, tb in zip(grad.switch_times, lim.switch_times):
        assert np.linalg.norm(_path(grad, ta)[-1] - _path(lim, tb)[-1]) <= 1e-6 * length


def test_the_fastest_joint_runs_at_the_limit(pair):
    grad, lim = pair
    assert lim.max_joint_speed == pytest.approx(LIMIT, rel=1e-9)
    assert lim.time_to_target < grad.time_to_target / 20       # 2.74 against 67.3
    assert lim.proof_ok and lim.lyapunov_nonincreasing and lim.domain_kept
    s = lim.summary()
    assert s["timing"] == "limit" and grad.summary()["timing"] == "gradient"
    assert s["time_to_target"] == lim.time_to_target
    assert "(timing limit)" in lim.report()
    # the velocity at a sample: its fastest joint at the limit, or the cap S
    model = Model.from_scenario(lim.scenario)
    plain = Model.from_scenario(grad.scenario)
    assert np.array_equal(model.gain, LIMIT_CAP * plain.gain)
    from armnav.core.lyapunov import joint_velocity
    from armnav.core.speed_limit import limited_velocity
    for k in range(0, len(lim.t), max(1, len(lim.t) // 50)):
        p, q = int(lim.mode[k]), lim.angles[k]
        v = joint_velocity(plain, p, q)
        w = limited_velocity(joint_velocity(model, p, q), model.vmax)
        s_k = np.max(np.abs(w)) / np.max(np.abs(v))
        assert np.allclose(w, s_k * v, rtol=1e-12, atol=0)     # one common factor
        assert s_k <= LIMIT_CAP * (1 + 1e-12)
        assert np.max(np.abs(w)) == pytest.approx(LIMIT, rel=1e-12) or s_k == pytest.approx(LIMIT_CAP)


def test_gradient_timing_is_unchanged(paper, paper_reach):
    """timing = "gradient" given explicitly is the default: the same gains, bit for bit."""
    sc = paper.replace(control=replace(paper.control, timing="gradient"))
    assert timing_factor(sc.control) == timing_factor(paper.control) == 1.0
    res = armnav.simulate(sc)
    assert np.array_equal(res.angles, paper_reach.angles) and res.switch_times == paper_reach.switch_times


def test_a_stall_is_found_where_the_gradient_run_finds_it(paper_rule):
    """Rule paper: the arm parks short of landmark 1 (MATH.md section 5); timed "limit" it parks
    at the same point of the same path."""
    sc = _limit(paper_rule.scenario)
    lim = armnav.simulate(sc)
    assert paper_rule.status == lim.status == "stalled"
    assert lim.stall["mode"] == paper_rule.stall["mode"] == 1
    assert abs(lim.stall["gap"] - paper_rule.stall["gap"]) < 2e-4          # 0.00084 against 0.00093
    assert np.linalg.norm(lim.final_end_effector - paper_rule.final_end_effector) < 1e-3
    assert lim.stall["speed_threshold"] == LIMIT_CAP * paper_rule.stall["speed_threshold"]


@pytest.mark.slow
@pytest.mark.parametrize("method", ["scipy", "rk4"])
def test_every_integrator_runs_it(pair, method):
    _, lim = pair
    sc = lim.scenario.replace(simulation=replace(lim.scenario.simulation, t_final=3.0, method=method, dt=4e-4))
    res = armnav.simulate(sc)
    assert res.status == "reached" and res.proof_ok
    assert res.time_to_target == pytest.approx(lim.time_to_target, rel=1e-5)
    assert res.max_joint_speed <= LIMIT * (1 + 1e-9)


def test_the_controller_commands_it(paper):
    from armnav.run.controller import Controller
    ctl = Controller(_limit(paper))
    plain = Controller(paper)
    q = np.array(paper.arm.initial_state, float)
    v, w = ctl.command(q), plain.command(q)
    assert np.max(np.abs(v)) == pytest.approx(LIMIT, rel=1e-12)
    assert np.allclose(v, w * (np.max(np.abs(v)) / np.max(np.abs(w))), rtol=1e-12, atol=0)
    assert ctl.stall_speed == LIMIT_CAP * plain.stall_speed


def test_several_arms_share_one_factor():
    sc = armnav.load_scenario(ROOT / "examples" / "two_arms.toml")
    sc = sc.replace(control=replace(sc.control, timing="limit", max_joint_speed=LIMIT),
                    simulation=replace(sc.simulation, t_final=20.0))
    res = armnav.simulate(sc)
    assert res.proof_ok if hasattr(res, "proof_ok") else all(r.domain_kept for r in res.arms)
    peak = max(r.max_joint_speed for r in res.arms)
    assert peak == pytest.approx(LIMIT, rel=1e-9)
    assert res.summary()["arms"][0]["timing"] == "limit"


@pytest.mark.parametrize("change, words", [
    (dict(timing="limit"), "`control.max_joint_speed` is required with `control.timing` = \"limit\""),
    (dict(timing="fast", max_joint_speed=1.0), "`control.timing` must be one of 'gradient', 'limit', got 'fast'"),
])
def test_bad_timing_names_the_field(paper, change, words):
    with pytest.raises(ScenarioError, match=words.replace("(", r"\(")):
        replace(paper.control, **change)


def test_a_prismatic_joint_needs_its_speed():
    sc = armnav.load_scenario(ROOT / "examples" / "prismatic.toml")
    ctl = replace(sc.control, max_joint_speed=1.0, max_length_speed=None)
    with pytest.raises(ScenarioError, match=r"`control.max_length_speed` is required with `control.timing` = "
                                            r"\"limit\" \(joint \d+ is prismatic\)"):
        sc.replace(control=replace(ctl, timing="limit"))
    ok = sc.replace(control=replace(ctl, timing="limit", max_length_speed=2.0))
    assert np.all(np.isfinite(Model.from_scenario(ok).vmax))


def test_toml_round_trip(tmp_path, paper):
    sc = _limit(paper)
    path = tmp_path / "limit.toml"
    path.write_text(sc.to_toml())
    assert 'timing = "limit"' in path.read_text()
    assert armnav.load_scenario(path) == sc
    assert "timing" not in paper.to_toml()


@pytest.mark.parametrize("command", ["run", "plan", "sweep", "tune", "physics", "compare"])
def test_cli_refuses_limit_without_a_speed(tmp_path, capsys, command):
    from conftest import run_cli
    code, _, err = run_cli([command, "--timing", "limit", "--out", str(tmp_path / "out")], capsys)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "`control.max_joint_speed`" in lines[0], err
    assert not (tmp_path / "out").exists()


def test_cli_run_with_timing_limit(tmp_path, capsys):
    import json
    from conftest import run_cli
    out = tmp_path / "out"
    code, text, err = run_cli(["run", str(ROOT / "examples" / "speed_limit.toml"), "--timing", "limit", "--out",
                               str(out), "--no-plots"], capsys)
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["timing"] == "limit" and summary["max_joint_speed"] == pytest.approx(1.0, rel=1e-9)
    assert "(timing limit)" in text


def test_sweep_summary_says_which_timing(tmp_path, paper):
    import json
    from armnav.studies import sweep
    from armnav.scenario.sampling import SweepSpec
    sc = _limit(paper).replace(simulation=replace(paper.simulation, t_final=5.0))
    run = sweep.run_sweep(sc, SweepSpec(samples=2, seed=0), tmp_path, workers=1, plots=False)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["timing"] == run.summary["timing"] == "limit"
    assert summary["time_to_target"] is None or summary["time_to_target"]["median"] < 5.0
