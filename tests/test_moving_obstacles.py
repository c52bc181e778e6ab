"""Moving obstacles (MATH.md section 11): o(t) inside the compiled obstacle term, its
derivatives, Rodas4's df/dt part, the proof check without dL/dt|_q, clearances against o(t),
an obstacle that outruns the arm, bad inputs, and time-invariant runs unchanged."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import armnav
from armnav import Obstacle, ScenarioError
from armnav.core.lyapunov import lyapunov, lyapunov_gradient, lyapunov_hessian

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "moving_obstacle.toml"
PATH = ((0.0, 15.0, 29.0), (0.6, 15.0, 25.5), (2.0, 14.0, 18.0), (5.0, 20.0, 12.0))


def _with(*obstacles, t_final=10.0, **control):
    sc = armnav.paper_example(t_final=t_final)
    if control:
        sc = sc.replace(control=replace(sc.control, **control))
    return sc.replace(obstacles=tuple(obstacles))


def _centre_by_hand(ob, t):
    """o(t) written independently of armnav: np.interp over the path, or center + v t."""
    t = np.asarray(t, float)
    if ob.path is not None:
        p = np.array(ob.path)
        return np.stack([np.interp(t, p[:, 0], p[:, 1]), np.interp(t, p[:, 0], p[:, 2])], axis=-1)
    return np.asarray(ob.center) + np.multiply.outer(t, np.asarray(ob.velocity or (0.0, 0.0)))


def _segment_distance(p, a, b):
    """Distance from points p (..., 2) to segments [a, b] (..., 2)."""
    u = b - a
    s = np.clip(np.sum((p - a) * u, axis=-1) / np.sum(u * u, axis=-1), 0.0, 1.0)
    return np.linalg.norm(a + s[..., None] * u - p, axis=-1)


# -- o(t) -------------------------------------------------------------------------------------

def test_centre_is_piecewise_linear_and_holds_the_last_point():
    ob = Obstacle(radius=0.5, center=None, path=PATH)
    ts = np.array([0.0, 0.3, 0.6, 0.61, 1.9, 2.0, 4.0, 5.0, 7.5, 1e4])
    np.testing.assert_allclose(ob.center_at(ts), _centre_by_hand(ob, ts), rtol=0, atol=1e-12)
    v = Obstacle(center=(1.0, 2.0), radius=0.5, velocity=(0.5, -1.0))
    np.testing.assert_allclose(v.center_at(3.0), [2.5, -1.0])
    assert not Obstacle(center=(1.0, 2.0), radius=0.5, velocity=(0.0, 0.0)).moving
    assert not Obstacle(center=None, radius=0.5, path=((0.0, 1.0, 2.0),)).moving


def test_centre_velocity_is_its_derivative_right_sided_at_knots():
    from armnav.terms.obstacles import center, motion_records
    ob = Obstacle(radius=0.5, center=None, path=PATH)
    rec = motion_records(*[(a,) for a in ob.knots()])
    r = int(rec[0])
    rng = np.random.default_rng(4)
    for t in np.r_[rng.uniform(0.0, 6.0, 20), [0.0, 0.6, 2.0, 5.0]]:
        ox, oy, vx, vy = center(rec, r, t)
        eps = 1e-7
        ahead = np.array(center(rec, r, t + eps)[:2])
        np.testing.assert_allclose((ahead - (ox, oy)) / eps, [vx, vy], rtol=1e-6, atol=1e-6)


# -- derivatives at random times ----------------------------------------------------------------

MOVERS = (Obstacle(radius=0.8, center=None, path=((0.0, 12.0, 12.0), (1.0, 9.0, 10.5), (3.0, 8.0, 13.0))),
          Obstacle(center=(16.0, 2.0), radius=0.6, velocity=(-0.5, 0.2)))


def _moving_model():
    return armnav.Model.from_scenario(_with(*MOVERS))


@pytest.mark.parametrize("t", [0.0, 0.37, 0.999999, 1.0, 1.000001, 2.2, 3.0, 4.5])
def test_gradient_and_hessian_against_central_differences(t):
    model = _moving_model()
    rng = np.random.default_rng(int(t * 1e6) % 2**32)
    q = model.phi0 + rng.normal(0.0, 0.02, model.n)
    assert armnav.core.lyapunov.domain_margin(model, 3, q, t) > 0
    g = lyapunov_gradient(model, 3, q, t)
    hss = lyapunov_hessian(model, 3, q, t)
    e = 1e-6
    for i in range(model.n):
        d = np.zeros(model.n)
        d[i] = e
        fd = (lyapunov(model, 3, q + d, t) - lyapunov(model, 3, q - d, t)) / (2 * e)
        assert fd == pytest.approx(g[i], rel=1e-6, abs=1e-6 * np.max(np.abs(g)))
        fdh = (lyapunov_gradient(model, 3, q + d, t) - lyapunov_gradient(model, 3, q - d, t)) / (2 * e)
        np.testing.assert_allclose(hss[:, i], fdh, rtol=1e-5, atol=1e-5 * np.max(np.abs(hss)))
    # the centre the term sees is o(t): L at t is L with fixed obstacles placed where they are then
    frozen = _with(*(Obstacle(center=tuple(_centre_by_hand(ob, t)), radius=ob.radius) for ob in MOVERS))
    assert lyapunov(armnav.Model.from_scenario(frozen), 3, q) == pytest.approx(lyapunov(model, 3, q, t), rel=1e-13)


@pytest.mark.parametrize("t", [0.21, 1.0, 1.7, 3.0, 3.6])
def test_kernel_time_derivative_against_central_differences(t):
    """Rodas4's df/dt (a forward difference, as RODAS): against a central difference of the
    right-hand side in t away from the knots, the one-sided one ahead at a knot."""
    from armnav.core.closed_loop import ModeDynamics
    from armnav.integrators.base import KernelInputs
    model = _moving_model()
    k = model.kernel
    c = model.math
    dyn = ModeDynamics(model, 2)
    q = model.phi0.copy()
    n = model.n
    tp, toff = model.term_params
    prm = c.mode_params(model, 2)
    f = dyn.fun(t, q)
    out = np.empty(n)
    inp = KernelInputs(prm, np.zeros(5), model.fixed, model.jt, tp, toff, model.gain, np.zeros(0),
                       np.zeros(3, np.bool_), np.zeros(3, np.bool_))
    pt = k.Point(np.empty(n + 1), np.empty(n + 1), np.zeros(n), np.zeros(n), np.zeros(0), np.zeros((2, n + 1)),
                 np.zeros((n + 1, 7)), np.empty((2, n + 1)))
    k._time_derivative(t, q, f, inp, pt, np.empty(n), out)
    e = 1e-5
    knot = t in (1.0, 3.0)
    ref = (dyn.fun(t + 2 * e, q) - f) / (2 * e) if knot else (dyn.fun(t + e, q) - dyn.fun(t - e, q)) / (2 * e)
    scale = np.max(np.abs(ref))
    assert scale > 0
    np.testing.assert_allclose(out, ref, rtol=1e-3, atol=1e-3 * scale)


# -- runs ---------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def example_runs():
    sc = armnav.load_scenario(EXAMPLE)
    sc = sc.replace(simulation=replace(sc.simulation, t_final=10.0))
    return sc, armnav.simulate(sc, method="compiled"), armnav.simulate(sc, method="scipy")


def test_compiled_agrees_with_scipy(example_runs):
    sc, a, b = example_runs
    assert str(a.status) == str(b.status)
    np.testing.assert_allclose(a.switch_times, b.switch_times, rtol=0, atol=2e-6)
    np.testing.assert_allclose(a.angles[-1], b.angles[-1], rtol=0, atol=1e-5)
    assert a.min_clearance == pytest.approx(b.min_clearance, rel=1e-3)
    ts = np.linspace(0.0, 10.0, 101)
    np.testing.assert_allclose(a.at(ts), b.at(ts), rtol=0, atol=1e-4)
    assert a.proof_ok and b.proof_ok


def test_crossing_obstacle_is_avoided_measured_independently(example_runs):
    sc, res, _ = example_runs
    ob = sc.obstacles[0]
    assert ob.moving
    pts = res.joint_positions()                       # (k, n+1, 2)
    o = _centre_by_hand(ob, res.t)                     # (k, 2), not armnav's o(t)
    d = _segment_distance(o[:, None, :], pts[:, :-1], pts[:, 1:]) - ob.radius
    assert np.min(d) > 0
    assert np.min(d) == pytest.approx(res.min_clearance, rel=1e-9)
    # it does cross the end effector's way: their paths meet (within the obstacle's radius)
    way = _segment_distance(o[:, None, :], res.end_effector[None, :-1], res.end_effector[None, 1:])
    assert np.min(way) < ob.radius
    assert "at t = " in res.report() and res.summary()["moving_obstacles"][0]["path"][0] == [0.0, 15.0, 29.0]


def test_obstacle_that_outruns_the_arm_fails_naming_the_link():
    """Every integrator ends the run `failed` naming the obstacle, the link, the time and the
    clearance lost: compiled and SciPy at the contact margin, the paper's fixed-step RK4 at its
    last step short of the obstacle (its next one would cross it), within a step or two of them."""
    import re
    sc = _with(Obstacle(center=(12.0, 5.5), radius=0.8, velocity=(-3.0, 0.0)), t_final=6.0)
    dt = 4e-4
    runs = {method: armnav.simulate(sc, method=method, max_wall_s=120, **({"dt": dt} if method == "rk4" else {}))
            for method in ("compiled", "scipy", "rk4")}
    said = {}
    for method, res in runs.items():
        assert str(res.status) == "failed", (method, res.message)
        m = re.match(r"obstacles\[(\d+)\] \(moving\) (?:caught|closed in on) link (\d+) at t = (\S+) in mode (\d+): "
                     r"the link's clearance to it fell from (\S+) at t = 0 to (\S+), lost by (\S+)", res.message)
        assert m, (method, res.message)
        said[method] = m.groups()
        assert float(m.group(3)) == pytest.approx(res.t[-1], abs=1e-5)
        assert float(m.group(6)) == pytest.approx(res.min_clearance, rel=1e-2)
    assert said["compiled"][:2] == said["scipy"][:2] == said["rk4"][:2] == ("0", "1")
    assert said["compiled"][3] == said["scipy"][3] == said["rk4"][3]          # the same mode
    for method in ("compiled", "scipy"):
        assert 2.0 < runs[method].t[-1] < 2.3
        assert runs[method].min_clearance < 1e-5
    # rk4 stops on its grid, before the contact, within about one of the obstacle's steps of it
    rk = runs["rk4"]
    assert runs["compiled"].t[-1] - 3 * dt < rk.t[-1] < runs["compiled"].t[-1]
    assert 0 < rk.min_clearance < 3.0 * 3 * dt                                   # the obstacle moves 3 dt a step
    assert "rk4's next step (dt = 0.0004)" in rk.message
    # the same way there (RK4's own error near the joint limits: ~3e-3 at this dt, ~1e-4 at dt = 1e-4)
    np.testing.assert_allclose(rk.switch_times, runs["compiled"].switch_times, atol=1e-2)


def test_cli_run_of_rk4_outrun_is_one_line_and_exit_1(tmp_path, capsys):
    """`armnav run` of it under rk4: a failed run like any other (exit 1, outputs written), its
    status line the sentence naming obstacle, link, time and clearance; not an input error (exit 2)."""
    import json
    from armnav.cli.commands import main
    p = tmp_path / "outrun.toml"
    p.write_text(_with(Obstacle(center=(12.0, 5.5), radius=0.8, velocity=(-3.0, 0.0)), t_final=6.0).to_toml())
    out = tmp_path / "out"
    assert main(["run", str(p), "--method", "rk4", "--dt", "4e-4", "--out", str(out), "--no-plots", "--no-progress"]) == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed" and s["message"].startswith("obstacles[0] (moving) closed in on link 1 at t = 2.12")
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "closed in on link 1" in ln]
    assert len(lines) == 1 and "lost by" in lines[0]


def test_proof_check_takes_off_the_obstacle_motion_and_can_fail():
    """An arm held back by a tight speed limit while an obstacle comes closer: L rises at fixed
    q, which the check takes off (dL/dt - dL/dt|_q <= 0); a rise of the rest still fails it."""
    from armnav.run.outcome import _lyapunov_check, _time_drift, _tolerance_noise
    sc = _with(Obstacle(radius=0.8, center=None, path=((0.0, 7.1, 2.0), (5.0, 7.1, 4.0))), max_joint_speed=1e-3)
    res = armnav.simulate(sc, method="compiled")
    model = armnav.Model.from_scenario(sc)
    noise = _tolerance_noise(model, res.angles, res.mode, 1e-8, 1e-10, res.t)
    drift = _time_drift(model, res.t, res.angles, res.mode)
    assert np.max(drift) > 0
    assert _lyapunov_check(res.lyapunov, res.mode, 1e-6, noise) > 1e-6          # without: a false alarm
    assert _lyapunov_check(res.lyapunov, res.mode, 1e-6, noise, drift) == 0.0
    assert res.proof_ok
    bumped = res.lyapunov.copy()
    bumped[len(bumped) // 2:] += 0.01 * abs(bumped[len(bumped) // 2])   # more than the obstacle explains
    assert _lyapunov_check(bumped, res.mode, 1e-6, noise, drift) > 1e-6
    assert _time_drift(armnav.Model.from_scenario(armnav.paper_example()), res.t, res.angles, res.mode) is None


@pytest.mark.slow
def test_controller_and_rk4_see_the_obstacle_move():
    ob = Obstacle(center=(16.0, 9.0), radius=0.8, velocity=(-1.0, 0.0))
    sc = _with(ob, t_final=0.2)
    ctl = armnav.Controller(sc)
    v0 = ctl.command(sc.arm.initial_angles, t=0.0).copy()
    ctl.reset()
    v1 = ctl.command(sc.arm.initial_angles, t=2.5)
    assert not np.allclose(v0, v1)
    ref = armnav.simulate(sc, method="scipy", t_eval=[0.2])
    rk = armnav.simulate(sc, method="rk4", dt=1e-4, t_eval=[0.2])
    np.testing.assert_allclose(rk.angles[-1], ref.angles[-1], atol=1e-3)


# -- time-invariant runs unchanged ----------------------------------------------------------------

def test_no_motion_is_the_fixed_obstacle_bit_for_bit():
    fixed = _with(Obstacle(center=(21.5, 20.0), radius=0.8), t_final=3.0)
    still = _with(Obstacle(center=(21.5, 20.0), radius=0.8, velocity=(0.0, 0.0)), t_final=3.0)
    one = _with(Obstacle(center=None, radius=0.8, path=((0.0, 21.5, 20.0),)), t_final=3.0)
    assert armnav.Model.from_scenario(fixed).time_breaks is None
    a = armnav.simulate(fixed, method="compiled")
    for sc in (still, one):
        assert armnav.Model.from_scenario(sc).time_breaks is None
        b = armnav.simulate(sc, method="compiled")
        assert np.array_equal(a.t, b.t) and np.array_equal(a.angles, b.angles)
        assert a.switch_times == b.switch_times


def test_paper_and_obstacle_examples_give_main_s_numbers():
    """Switch times recorded on main before moving obstacles existed (t_final = 60): the paper's
    to the last bit, the obstacle example's within 1e-7 (the floor of eq. 8' moves them by < 4e-8)."""
    expect = {"paper": [0.320912735899357, 0.5129609428946129, 0.538076704857727, 1.2149766258761112],
              "obstacle": [0.32115036317938306, 0.5158811623369164, 0.5563617458781316, 1.2227015205539]}
    for name, times in expect.items():
        sc = armnav.load_scenario(ROOT / "examples" / f"{name}.toml")
        res = armnav.simulate(sc, method="compiled", t_final=60.0)
        np.testing.assert_allclose(res.switch_times, times, rtol=1e-12 if name == "paper" else 1e-7)
        if name == "obstacle":
            assert not np.allclose(res.switch_times, times, rtol=1e-12, atol=0)   # the floor is there


# -- the scenario file ----------------------------------------------------------------------------

def _table(**ob):
    data = armnav.paper_example().to_dict()
    data["obstacles"] = [{"radius": 0.8, **ob}]
    return data


@pytest.mark.parametrize("ob, words", [
    ({"center": [15.0, 29.0], "velocity": [0.0, -5.0], "path": [[0.0, 15.0, 29.0]]},
     "`obstacles[0]` gives both `velocity` and `path`"),
    ({"path": [[0.0, 15.0, 29.0], [1.0, 15.0, 25.0], [1.0, 14.0, 20.0]]}, "`obstacles[0].path[2]`: the times"),
    ({"path": [[0.0, 15.0, 29.0], [2.0, 15.0, 25.0], [1.0, 14.0, 20.0]]}, "`obstacles[0].path[2]`: the times"),
    ({"path": [[0.0, 15.0, 29.0], [1.0, float("nan"), 25.0]]}, "`obstacles[0].path[1][1]` must be finite"),
    ({"path": [[0.0, 15.0, 29.0], [1.0, 25.0]]}, "`obstacles[0].path[1]` must have 3 entries"),
    ({"path": [[0.5, 15.0, 29.0], [1.0, 15.0, 25.0]]}, "`obstacles[0].path[0]` must start at t = 0"),
    ({"path": []}, "`obstacles[0].path` must be a non-empty list"),
    ({"path": [15.0, 29.0]}, "`obstacles[0].path[0]` must be a list of numbers"),
    ({"center": [15.0, 28.0], "path": [[0.0, 15.0, 29.0]]}, "`obstacles[0].center` = [15.0, 28.0] must be the first"),
    ({"center": [15.0, 29.0], "velocity": [1.0, 2.0, 3.0]}, "`obstacles[0].velocity` must have 2 entries"),
    ({"center": [15.0, 29.0], "velocity": [1.0, float("inf")]}, "`obstacles[0].velocity[1]` must be finite"),
    ({"velocity": [1.0, 2.0]}, "missing key `obstacles[0].center`"),
])
def test_bad_inputs_are_one_line_naming_the_field(ob, words):
    with pytest.raises(ScenarioError) as err:
        armnav.from_dict(_table(**ob))
    assert words in str(err.value) and "\n" not in str(err.value)


def test_file_round_trip_and_the_example_loads():
    sc = armnav.load_scenario(EXAMPLE)
    assert sc.obstacles[0].path == PATH and sc.obstacles[0].center == (15.0, 29.0)
    assert armnav.from_dict(sc.to_dict()) == sc
    v = _with(Obstacle(center=(15.0, 29.0), radius=0.8, velocity=(0.0, -5.0)))
    import tomllib
    assert armnav.from_dict(tomllib.loads(v.to_toml())) == v


def test_commands_that_treat_obstacles_as_fixed_refuse_in_one_line():
    sc = _with(Obstacle(center=(15.0, 29.0), radius=0.8, velocity=(0.0, -5.0)))
    with pytest.raises(ScenarioError, match=r"^`obstacles\[0\]\.velocity`: `armnav plan` .* does not support moving"):
        armnav.plan(sc, budget_s=5.0)
    with pytest.raises(ScenarioError, match=r"^`obstacles\[0\]\.velocity`: `armnav compare` .* does not support moving"):
        armnav.compare(sc)


def test_viewer_payload_places_the_obstacle_at_each_frame(example_runs):
    from armnav.viewer.payload import run_payload
    sc, res, _ = example_runs
    data = run_payload(res, frames=40)
    centres = np.array(data["obstacle_centers"])          # (frames, m, 2)
    assert centres.shape == (40, 1, 2)
    np.testing.assert_allclose(centres[:, 0], _centre_by_hand(sc.obstacles[0], np.array(data["t"])), atol=1e-3)
    assert run_payload(armnav.simulate(armnav.paper_example(t_final=1.0)), frames=10)["obstacle_centers"] is None


def test_fast_crossing_keeps_the_proof_and_the_clearance_on_every_integrator():
    """An obstacle at speed 20 sweeps through the arm's workspace: no false alarm of the proof
    check on SciPy's long steps (dL/dt|_q is taken over sub-intervals of the dense output), and
    a clearance measured on a fine grid against o(t) that stays positive and matches the report."""
    ob = Obstacle(center=(40.0, 7.5), radius=0.5, velocity=(-20.0, 0.0))
    sc = _with(ob, t_final=2.0)
    for method in ("compiled", "scipy"):
        res = armnav.simulate(sc, method=method)
        assert res.proof_ok, (method, res.message)
        ts = np.linspace(0.0, res.t[-1], 20001)
        pts = sc.arm.chain.positions(res.at(ts))
        d = _segment_distance(_centre_by_hand(ob, ts)[:, None], pts[:, :-1], pts[:, 1:]) - ob.radius
        assert np.min(d) > 0 and np.min(d) == pytest.approx(res.min_clearance, rel=1e-2)


# -- the proof check's own quadrature (issue 27) ---------------------------------------------

def test_time_drift_stays_inside_each_step_and_bounds_its_error():
    """The drift's rates are taken inside each step: at a knot (where steps end) a difference
    across it mixes two pieces' velocities; a fast piece between two knots 1e-7 apart made that
    error larger than L itself. On a smooth value the returned error bound covers the true error."""
    from armnav.run.outcome import time_drift
    knots = np.array([0.0, 1.0, 1.0 + 1e-7, 3.0])
    level = np.array([0.0, 1.0, 2.0, 2.5])          # L(q, t) = o(t), piecewise linear, a jump of 1 in 1e-7

    def value(ts, ys, ms):
        return np.interp(ts, knots, level) + 0.0 * ys[:, 0]
    t = np.array([0.0, 0.5, 1.0, 1.0 + 1e-7, 2.0, 3.0])
    y = np.zeros((t.size, 1))
    drift, err = time_drift(value, t, y, np.ones(t.size, int))
    exact = np.diff(np.interp(t, knots, level))
    np.testing.assert_allclose(drift, exact, rtol=1e-6, atol=1e-12)
    assert np.all(err <= 1e-6 * np.abs(exact) + 1e-12)

    def smooth(ts, ys, ms):
        return np.sin(7.0 * ts) + 0.0 * ys[:, 0]
    t = np.linspace(0.0, 3.0, 7)
    y = np.zeros((t.size, 1))
    tol = np.full(t.size - 1, 1e-9)
    drift, err = time_drift(smooth, t, y, np.ones(t.size, int), tol=tol)
    true = np.abs(drift - np.diff(np.sin(7.0 * t)))
    assert np.all(true <= err + 1e-7) and np.max(true) < 1e-6


def test_no_false_alarm_for_knots_close_together():
    """A path with two knots 1e-7 apart (the obstacle jumps 0.6 between them, near the arm):
    the compiled run's proof check saw L_p rise by 35.9 (relative), its own quadrature's error."""
    ob = Obstacle(center=None, radius=0.8, path=((0.0, 15.0, 29.0), (0.6, 15.0, 25.5), (0.6 + 1e-7, 15.6, 25.3),
                                                 (5.0, 20.0, 12.0)))
    res = armnav.simulate(_with(ob, t_final=20.0), method="compiled")
    assert res.lyapunov_nonincreasing, res.message
    assert "rose" not in res.message and res.clearance_kept


def test_no_false_alarm_for_a_smooth_path_across_the_target():
    """An obstacle on a smooth path (41 knots) across the target while the arm rests there."""
    u = np.linspace(0.0, 1.0, 41)
    path = ((0.0, -1.0, 27.5),) + tuple((80.0 + 5.0 * s, -1.0 + 10.0 * s, 28.5 + np.sin(np.pi * (s - 0.5)))
                                        for s in u)
    res = armnav.simulate(_with(Obstacle(center=None, radius=0.6, path=path), t_final=120.0), method="compiled")
    assert res.lyapunov_nonincreasing, res.message
    assert res.clearance_kept


@pytest.mark.parametrize("motion, field", [(dict(path=((0.0, 15.0, 29.0), (5.0, 1e200, 12.0))), "path"),
                                           (dict(center=(15.0, 29.0), velocity=(1e198, 0.0)), "velocity")])
def test_an_obstacle_going_beyond_float64s_resolution_is_refused_naming_it(motion, field):
    """Issue 27: a path to x = 1e200 was refused as "`arm.lengths`: the shortest link ..."."""
    from importlib import import_module
    sc = _with(Obstacle(radius=0.8, **motion), t_final=10.0)
    with pytest.raises(ScenarioError, match=rf"^`obstacles\[0\].{field}` goes to a coordinate of 1e\+(200|199) "):
        import_module("armnav.run.driver").check(sc)
