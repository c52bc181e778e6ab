"""The floor under the obstacle barriers (MATH.md section 8, eq. 8'):
L_p = F (xi + eta A + sum tau/S + B) + eps B, and the clearance it certifies.

The value is checked against the formula written out here in NumPy, the gradient and Hessian
against central differences where F is small (at and near the target, where the floor is
what holds the barrier), on a revolute arm, a prismatic one and with a moving obstacle; a run
without obstacles computes exactly what eq. (8) does; a run's certified clearance is a lower
bound of what it measured; a clearance below the contact tolerance is contact, never kept."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import armnav
from armnav.core.kinematics import joint_positions
from armnav.core.lyapunov import lyapunov, lyapunov_gradient, lyapunov_hessian
from armnav.run.model import Model
from armnav.core.clearance import clearance_functions, distances, floor_clearance
from armnav.run.outcome import clearance_bounds, contact_tolerance
from armnav.scenario.schema import Obstacle
from armnav.terms import compose
from test_obstacles import _random_model

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _at_target(model, offset):
    """The model with its target moved to the end effector plus ``offset`` (F = |offset|^2/2)."""
    x = joint_positions(model.base, model.lengths, model.phi0)[-1]
    centers = model.centers.copy()
    centers[-1] = x + np.asarray(offset, float)
    return dataclasses.replace(model, centers=centers)


def _reference(model, p, phi):
    """Eq. (8') in NumPy, from the scenario's numbers (a revolute arm, fixed obstacles)."""
    pts = joint_positions(model.base, model.lengths, phi)
    x = pts[-1]
    f = 0.5 * np.sum((x - model.centers[-1]) ** 2)              # attractor = target
    a = 0.5 * np.sum((x - model.centers[p - 1]) ** 2)
    absphi = np.sqrt(phi * phi + 1e-18) - 1e-9
    s = np.concatenate([[phi[0] - model.theta, math.pi - model.theta - absphi[0]], model.joint_max - absphi[1:]])
    w = clearance_functions(pts, model.obstacle_centers, model.obstacle_radii)
    b = float(np.sum(model.obstacle_beta / w))
    eps = 0.01 * model.radii[-1] ** 2 / 2
    return f * (model.xi + model.eta[p - 1] * a + np.sum(model.tau / s) + b) + eps * b, eps * b


def _central(f, x, h=1e-6):
    return np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.size)])


@pytest.mark.parametrize("seed", range(6))
def test_value_is_eq_8_prime_and_the_floor_holds_where_f_vanishes(seed):
    rng = np.random.default_rng(seed)
    model = _random_model(rng, int(rng.integers(2, 7)), int(rng.integers(1, 4)))
    for offset in ((0.0, 0.0), (0.3, -0.2), (3.0, 1.0)):
        m = _at_target(model, offset)
        p = m.h + 1
        ref, floor_part = _reference(m, p, m.phi0)
        assert math.isclose(lyapunov(m, p, m.phi0), ref, rel_tol=1e-12)
    # F = 0 exactly: L is the floor alone, eps B > 0
    m = _at_target(model, (0.0, 0.0))
    assert math.isclose(lyapunov(m, m.h + 1, m.phi0), _reference(m, m.h + 1, m.phi0)[1], rel_tol=1e-12)
    assert lyapunov(m, m.h + 1, m.phi0) > 0


def _check_derivatives(model, p, q, t=0.0):
    g = lyapunov_gradient(model, p, q, t)
    g_fd = _central(lambda y: lyapunov(model, p, y, t), q)
    assert np.max(np.abs(g - g_fd)) <= 1e-6 * np.max(np.abs(g_fd)) + 1e-10, (g, g_fd)
    h = lyapunov_hessian(model, p, q, t)
    h_fd = _central(lambda y: lyapunov_gradient(model, p, y, t), q)
    assert np.max(np.abs(h - h_fd)) <= 1e-5 * np.max(np.abs(h_fd)) + 1e-9, (h, h_fd)


@pytest.mark.parametrize("seed", range(6))
def test_gradient_and_hessian_near_the_target_match_central_differences(seed):
    rng = np.random.default_rng(100 + seed)
    model = _random_model(rng, int(rng.integers(2, 7)), int(rng.integers(1, 4)))
    for offset in ((0.0, 0.0), (1e-3, 2e-3), (0.2, 0.1)):
        m = _at_target(model, offset)
        _check_derivatives(m, m.h + 1, m.phi0)


def _near_target(sc):
    """The scenario with its target moved onto the initial end effector (F = 0 at t = 0)."""
    x = sc.arm.chain.positions(np.array(sc.arm.initial_state, float))[-1]
    return sc.replace(target=dataclasses.replace(sc.target, center=(float(x[0]), float(x[1]))))


def test_prismatic_arm_and_moving_obstacle_derivatives_with_the_floor():
    sc = armnav.load_scenario(EXAMPLES / "prismatic.toml")
    pts = sc.arm.chain.positions(np.array(sc.arm.initial_state, float))
    # two disks 0.25 clear of every link, near the middle of the arm
    rng = np.random.default_rng(5)
    near = []
    while len(near) < 2:
        c = pts[len(pts) // 2] + rng.uniform(-2.0, 2.0, 2)
        if 0.45 < np.min(distances(pts, c[None, :])) < 1.5:
            near.append((float(c[0]), float(c[1])))
    sc = sc.replace(landmarks=(), obstacles=(Obstacle(center=near[0], radius=0.2),
                                             Obstacle(center=near[1], radius=0.2, velocity=(0.3, -0.1))))
    sc = _near_target(sc)
    model = Model.from_scenario(sc)
    assert model.prismatic.any() and model.obstacle_motion is not None
    q = np.array(sc.arm.initial_state, float)
    for t in (0.0, 0.7):
        _check_derivatives(model, model.h + 1, q, t)
    # the floor is there: with eps = 0 L is smaller by eps B
    tp, toff = model.term_params
    prm = compose.mode_params(model, model.h + 1)
    zero = prm.copy()
    zero[compose.EPS] = 0.0
    with_floor = model.math.value_at(0.0, q, prm, model.fixed, model.jt, tp, toff)[0]
    without = model.math.value_at(0.0, q, zero, model.fixed, model.jt, tp, toff)[0]
    assert with_floor > without + 1e-3 * compose.floor(model) * 0.01


def test_without_obstacles_the_floor_changes_nothing():
    """The paper's example has no task-space term: L_p, its gradient and the kernel's right-hand
    side are eq. (8)'s, bit for bit, whatever eps is."""
    sc = armnav.paper_example()
    model = Model.from_scenario(sc)
    tp, toff = model.term_params
    q = model.phi0 + 0.01
    for p in range(1, model.h + 2):
        prm = compose.mode_params(model, p)
        zero = prm.copy()
        zero[compose.EPS] = 0.0
        args = (model.fixed, model.jt, tp, toff)
        assert model.math.value_at(0.0, q, prm, *args) == model.math.value_at(0.0, q, zero, *args)
        assert np.array_equal(model.math.gradient_at(0.0, q, prm, *args), model.math.gradient_at(0.0, q, zero, *args))


def test_floor_clearance_and_the_contact_tolerance():
    # sqrt(R^2 + 2 eps beta / L) - R, the smallest over the obstacles
    b = floor_clearance(1e-3, np.array([0.01, 0.02]), np.array([0.5, 0.1]), 2.0)
    assert math.isclose(b, min(math.sqrt(0.25 + 1e-5) - 0.5, math.sqrt(0.01 + 2e-5) - 0.1), rel_tol=1e-9)
    assert floor_clearance(1e-3, np.zeros(0), np.zeros(0), 1.0) == math.inf
    assert contact_tolerance([0.012, 0.5]) == pytest.approx(1.2e-8)
    bounds = clearance_bounds(1e-3, np.array([0.01]), np.array([0.5]), np.arange(6.0), np.array([1, 1, 1, 2, 2, 2]),
                              np.array([4.0, 3.0, 2.0, 9.0, 8.0, 8.5]), np.full(6, 0.2))
    assert [b["mode"] for b in bounds] == [1, 2]
    assert bounds[0]["bound"] == pytest.approx(floor_clearance(1e-3, [0.01], [0.5], 4.0))
    assert bounds[1]["bound"] == pytest.approx(floor_clearance(1e-3, [0.01], [0.5], 9.0))


def test_the_obstacle_example_certifies_its_clearance():
    """Every mode's certified clearance is positive and below what the run measured; the report
    prints them beside the measured minimum."""
    sc = armnav.load_scenario(EXAMPLES / "obstacle.toml")
    res = armnav.simulate(sc, t_final=80.0)
    assert res.clearance_kept and res.proof_ok
    bounds = res.clearance_bounds
    assert [b["mode"] for b in bounds] == sorted({int(p) for p in res.mode})
    for b in bounds:
        assert 0 < b["bound"] <= b["measured"]
    assert "clearance certified" in res.report()
    assert res.summary()["clearance_bounds"] == bounds
