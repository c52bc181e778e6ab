"""The online Controller: the same numbers as simulate's right-hand side, the same switches."""

from dataclasses import replace

import numpy as np
import pytest

import armnav
from armnav.run.controller import Controller, velocity_field
from armnav.core.closed_loop import ModeDynamics
from armnav.run.model import Model
from armnav.scenario.schema import Obstacle


def _limited(sc, vmax=1.0):
    return sc.replace(control=replace(sc.control, max_joint_speed=vmax))


def _drive(ctl, res, model):
    """Feed the controller the run's samples in order, and just past each switch the state at the
    switch nudged along the old mode's velocity (as a sampled loop would see it). Returns the
    largest relative difference between the controller's commands and simulate's RHS."""
    worst = 0.0
    switches = list(res.switch_times)
    for t, phi, p in zip(res.t, res.angles, res.mode):
        while switches and switches[0] <= t:
            s = switches.pop(0)
            phi_s = res.at([s])[0]
            old = ModeDynamics(model, ctl.mode).fun(s, phi_s)
            ctl.command(phi_s + 1e-6 * old / np.max(np.abs(old)), s)
        v = ctl.command(phi, t)
        assert ctl.mode == p, f"controller in mode {ctl.mode}, simulate in mode {p} at t = {t}"
        ref = ModeDynamics(model, int(p)).fun(t, phi)
        worst = max(worst, float(np.max(np.abs(v - ref)) / np.max(np.abs(ref))))
    return worst


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("limit", [None, 1.0])
def test_commands_and_switches_follow_simulate(paper, compiled, limit):
    sc = paper if limit is None else _limited(paper, limit)
    res = armnav.simulate(sc, t_final=20.0)
    ctl = Controller(sc, compiled=compiled)
    assert ctl.compiled is compiled
    worst = _drive(ctl, res, Model.from_scenario(sc))
    assert worst < 1e-11
    assert ctl.switch_times == pytest.approx(res.switch_times, abs=1e-12)
    assert ctl.mode == sc.arm.n - 1  # h + 1 = 5 on the paper's example
    assert len(ctl.switch_times) == len(sc.landmarks)


def test_obstacle_commands_follow_simulate(paper):
    sc = paper.replace(obstacles=(Obstacle((15.0, 12.0), 1.0),))
    res = armnav.simulate(sc, t_final=1.0)
    for compiled in (False, True):
        ctl = Controller(sc, compiled=compiled)
        assert _drive(ctl, res, Model.from_scenario(sc)) < 1e-11


@pytest.mark.parametrize("compiled", [True, False])
def test_landmark_attractor_commands_follow_simulate(paper, compiled):
    sc = _limited(paper).replace(control=replace(_limited(paper).control, attractor="landmark"))
    res = armnav.simulate(sc, t_final=100.0)
    ctl = Controller(sc, compiled=compiled)
    assert _drive(ctl, res, Model.from_scenario(sc)) < 1e-11
    assert len(ctl.switch_times) == len(res.switch_times) >= 1


def test_sampled_loop_switches_where_simulate_does(paper):
    """A kinematic arm under the controller at 1 kHz (zero-order hold, exact joint speeds) visits
    the landmarks at the instants simulate finds, to within a few samples, and reaches."""
    sc = _limited(paper)
    res = armnav.simulate(sc, t_final=10.0)
    ctl = Controller(sc)
    dt, phi = 1e-3, np.array(sc.arm.initial_angles)
    k = 0
    while ctl.status != "reached" and k < 80_000:
        phi = phi + dt * ctl.command(phi, k * dt)
        k += 1
    assert len(ctl.switch_times) == 4
    assert np.max(np.abs(np.array(ctl.switch_times) - res.switch_times)) < 0.02
    assert ctl.status == "reached"   # simulate: inside the target disk from t = 69.2
    assert abs(k * dt - armnav.simulate(sc).time_to_target) < 0.1


def test_status_reset_and_bad_input(paper):
    ctl = Controller(paper)
    phi0 = np.array(paper.arm.initial_angles)
    v = ctl.command(phi0)
    assert ctl.status == "moving" and ctl.mode == 1
    assert np.allclose(v, ModeDynamics(Model.from_scenario(paper), 1).fun(0.0, phi0), rtol=1e-12)
    outside = phi0.copy()
    outside[0] = 0.1          # below theta = pi/7: outside D
    assert np.all(ctl.command(outside) == 0) and ctl.status == "outside"
    with pytest.raises(ValueError, match="shape"):
        ctl.command(phi0[:3])
    with pytest.raises(ValueError, match="finite"):
        ctl.command(np.full(6, np.nan))
    # strings, None, complex or boolean angles and a non-finite or non-numeric time name the argument
    for bad in ("abc", None, phi0.astype(complex), np.ones(6, bool)):
        with pytest.raises(ValueError, match="`phi` must be an array of 6 real numbers"):
            ctl.command(bad)
    for bad_t in (float("nan"), "x", True):
        with pytest.raises(ValueError, match="`t` must be a finite number or None"):
            ctl.command(phi0, bad_t)
    # at a minimum short of the goal the command vanishes: stalled (rule "paper", MATH.md section 5)
    sc = paper.replace(control=replace(paper.control, switching="paper"))
    res = armnav.simulate(sc, t_final=50.0)
    assert res.status == "stalled"
    ctl = Controller(sc)
    ctl.command(phi0)
    ctl.command(res.angles[-1])
    assert ctl.status == "stalled" and ctl.mode == 1
    ctl.reset()
    assert ctl.mode == 1 and ctl.switch_times == [] and ctl.status == "moving"


def test_velocity_field_compiled_equals_numpy(paper):
    sc = _limited(paper, 0.5)
    model = Model.from_scenario(sc)
    fast, slow = velocity_field(model, sc), velocity_field(model)
    rng = np.random.default_rng(3)
    for _ in range(20):
        phi = np.array(sc.arm.initial_angles) + rng.uniform(-0.2, 0.2, 6)
        p = int(rng.integers(1, 6))
        a, b = fast(phi, p), slow(phi, p)
        assert np.allclose(a[0], b[0], rtol=1e-11, atol=1e-14)
        assert a[1:] == pytest.approx(b[1:], rel=1e-10)


def test_switch_times_are_numbers_without_t(paper):
    """A command given no time counts as time its number since the reset."""
    res = armnav.simulate(paper, t_final=20.0)
    model = Model.from_scenario(paper)
    ctl = Controller(paper)
    expected, k = [], 0

    def command(phi):
        nonlocal k
        mode = ctl.mode
        ctl.command(phi)
        expected.extend([float(k)] * (ctl.mode - mode))
        k += 1
    switches = list(res.switch_times)
    for t, phi in zip(res.t, res.angles):
        while switches and switches[0] <= t:
            s = switches.pop(0)
            phi_s = res.at([s])[0]
            old = ModeDynamics(model, ctl.mode).fun(s, phi_s)
            command(phi_s + 1e-6 * old / np.max(np.abs(old)))
        command(phi)
    assert ctl.switch_times == expected and len(expected) == len(paper.landmarks)
    assert all(isinstance(v, float) for v in ctl.switch_times)
    ctl.reset()
    assert ctl.switch_times == []
