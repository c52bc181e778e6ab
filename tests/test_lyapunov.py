"""Eqs. (6)-(12): the margins, L_p, its exact gradient and Hessian against finite differences."""

import math

import numpy as np
from hypothesis import given, settings, strategies as st

from armnav.core.lyapunov import joint_velocity, lyapunov, lyapunov_gradient, lyapunov_hessian, margins
from conftest import random_arm_model


def test_margins_follow_math_md():
    phi = np.array([math.pi / 2, -2.0, 0.5])
    s = margins(phi, math.pi / 7, np.array([2.5, 2.6]))
    np.testing.assert_allclose(s, [math.pi / 2 - math.pi / 7, math.pi - math.pi / 7 - math.pi / 2, 0.5, 2.1])


def test_paper_start_is_inside_domain(paper):
    from armnav.run.model import Model
    m = Model.from_scenario(paper)
    assert np.all(margins(m.phi0, m.theta, m.joint_max) > 0)  # the paper's printed S_1 would be < 0
    assert m.phi0[0] - m.theta > 0 > m.theta - m.phi0[0]


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 10), st.integers(0, 2**32 - 1))
def test_gradient_matches_central_differences(n, seed):
    rng = np.random.default_rng(seed)
    m = random_arm_model(rng, n)
    phi = m.phi0
    for p in range(1, m.h + 2):
        f = lyapunov_gradient(m, p, phi)
        e = 1e-6
        fd = np.array([(lyapunov(m, p, phi + e * np.eye(n)[i]) - lyapunov(m, p, phi - e * np.eye(n)[i])) / (2 * e)
                       for i in range(n)])
        scale = max(1.0, np.max(np.abs(f)))
        np.testing.assert_allclose(f, fd, rtol=1e-6, atol=1e-6 * scale)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 9), st.integers(0, 2**32 - 1))
def test_hessian_matches_differences_of_gradient(n, seed):
    rng = np.random.default_rng(seed)
    m = random_arm_model(rng, n)
    phi = m.phi0
    p = int(rng.integers(1, m.h + 2))
    hess = lyapunov_hessian(m, p, phi)
    e = 1e-6
    fd = np.array([(lyapunov_gradient(m, p, phi + e * np.eye(n)[i]) - lyapunov_gradient(m, p, phi - e * np.eye(n)[i]))
                   / (2 * e) for i in range(n)])
    np.testing.assert_allclose(hess, fd, rtol=1e-5, atol=1e-5 * max(1.0, np.max(np.abs(hess))))
    np.testing.assert_allclose(hess, hess.T, rtol=1e-12, atol=1e-12 * np.max(np.abs(hess)))


def test_controller_decreases_lyapunov(paper):
    from armnav.run.model import Model
    m = Model.from_scenario(paper)
    for p in range(1, m.h + 2):
        f = lyapunov_gradient(m, p, m.phi0)
        v = joint_velocity(m, p, m.phi0)
        assert math.isclose(f @ v, -np.sum(m.gain * f * f), rel_tol=1e-12)  # dL/dt (Sec. V)
        assert f @ v < 0


def test_lyapunov_value_is_eq8():
    rng = np.random.default_rng(1)
    m = random_arm_model(rng, 4)
    from armnav.core.kinematics import end_effector
    x = end_effector(m.base, m.lengths, m.phi0)
    c = 0.5 * np.sum((x - m.target) ** 2)
    a = 0.5 * np.sum((x - m.centers[0]) ** 2)
    s = margins(m.phi0, m.theta, m.joint_max)
    assert math.isclose(lyapunov(m, 1, m.phi0), c * (m.xi + m.eta[0] * a + np.sum(m.tau / s)), rel_tol=1e-13)


def test_lyapunov_many_matches_lyapunov_with_and_without_obstacles():
    from dataclasses import replace
    from armnav.core.lyapunov import lyapunov_many
    rng = np.random.default_rng(7)
    m = random_arm_model(rng, 5)
    phis = m.phi0 + rng.normal(0, 0.01, (6, 5))
    modes = rng.integers(1, m.h + 2, 6)
    far = replace(m, obstacle_centers=np.array([[40.0, 40.0]]), obstacle_radii=np.array([1.0]),
                  obstacle_beta=np.array([0.5]))
    for model in (m, far):
        many = lyapunov_many(model, modes, phis)
        one = [lyapunov(model, int(p), y) for p, y in zip(modes, phis)]
        np.testing.assert_allclose(many, one, rtol=1e-13)
    assert not np.allclose(lyapunov_many(far, modes, phis), lyapunov_many(m, modes, phis), rtol=1e-9)


def test_joint_velocity_many_matches_one_at_a_time():
    from dataclasses import replace
    from armnav.core.lyapunov import joint_velocity_many
    from armnav.core.speed_limit import limited_velocity, limited_velocity_many
    rng = np.random.default_rng(11)
    m = random_arm_model(rng, 6)
    phis = m.phi0 + rng.normal(0, 0.02, (5, 6))
    phis[0, 3] = 0.0  # on the |phi| kink
    modes = rng.integers(1, m.h + 2, 5)
    obs = replace(m, obstacle_centers=np.array([[30.0, -30.0]]), obstacle_radii=np.array([1.0]),
                  obstacle_beta=np.array([0.3]))
    for model in (m, obs):
        many = joint_velocity_many(model, modes, phis)
        one = np.array([joint_velocity(model, int(p), y) for p, y in zip(modes, phis)])
        np.testing.assert_allclose(many, one, rtol=1e-12, atol=1e-15)
    vmax = np.full(6, 0.5 * np.max(np.abs(many)))
    np.testing.assert_allclose(limited_velocity_many(many, vmax),
                               [limited_velocity(v, vmax) for v in many], rtol=1e-14)
