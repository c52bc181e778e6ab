"""Eqs. (1)-(2): joint positions, and the kinematic model as the time derivative of eq. (1)."""

import numpy as np
from hypothesis import given, settings, strategies as st

from armnav.core.kinematics import end_effector, end_effector_velocity, joint_positions, levers, reach


def test_joint_positions_by_hand():
    base = np.array([5.0, 5.0])
    pts = joint_positions(base, np.array([1.0, 2.0]), np.array([np.pi / 2, -np.pi / 2]))
    np.testing.assert_allclose(pts, [[5, 5], [5, 6], [7, 6]], atol=1e-14)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 12), st.integers(0, 2**32 - 1))
def test_eq2_is_time_derivative_of_eq1(n, seed):
    rng = np.random.default_rng(seed)
    base, lengths = rng.uniform(-5, 5, 2), rng.uniform(0.1, 3, n)
    phi, v = rng.uniform(-3, 3, n), rng.uniform(-2, 2, n)
    e = 1e-6
    fd = (end_effector(base, lengths, phi + e * v) - end_effector(base, lengths, phi - e * v)) / (2 * e)
    pts = joint_positions(base, lengths, phi)
    np.testing.assert_allclose(end_effector_velocity(pts, v), fd, rtol=1e-7, atol=1e-7)
    # the paper's explicit form of eq. (2), with its inner sums over the links before i
    x, y = pts[-1]
    big = np.cumsum(phi)
    xdot = -sum(v[i] * (y - base[1] - sum(lengths[j] * np.sin(big[j]) for j in range(i))) for i in range(n))
    ydot = sum(v[i] * (x - base[0] - sum(lengths[j] * np.cos(big[j]) for j in range(i))) for i in range(n))
    np.testing.assert_allclose([xdot, ydot], fd, rtol=1e-7, atol=1e-7)


def test_levers_are_columns_of_jacobian():
    rng = np.random.default_rng(3)
    base, lengths, phi = rng.uniform(-1, 1, 2), rng.uniform(0.5, 2, 5), rng.uniform(-2, 2, 5)
    j = levers(joint_positions(base, lengths, phi))
    for i in range(5):
        d = np.zeros(5); d[i] = 1e-6
        fd = (end_effector(base, lengths, phi + d) - end_effector(base, lengths, phi - d)) / 2e-6
        np.testing.assert_allclose(j[i], fd, rtol=1e-7, atol=1e-8)


def test_reach_annulus():
    assert reach(np.array([4.2] * 6)) == (0.0, 25.2)
    assert reach(np.array([5.0, 1.0, 1.0])) == (3.0, 7.0)
