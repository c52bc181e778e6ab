"""The paper's Sec. VI example solved a second way, from MATH.md sections 1-7 alone: eq. 1's
kinematics (tests/mathref.py), the margins of section 3 with the exact |phi| (sign(0) = 0), L_p
of eq. 8, its gradient by hand as section 4 writes it (checked against central differences),
eq. 12's controller, the `reach` rule of section 5 as a terminal event, and SciPy's LSODA at
rtol 1e-12. Nothing of armnav's math is imported. armnav's paper example (its default path,
the golden numbers of tests/test_paper_example.py) must agree with it.

Measured: this reference against Radau at rtol 1e-12, switch times within 9e-11 and the end
effector at t = 500 within 8e-11; armnav's default run against this reference, switch times
within 3.1e-9, the end effector within 5.8e-10, the angles at instants of every mode within
7.1e-9, the time it enters the target disk within 8.4e-6 (the approach is slow there: a small
error in X is a larger one in time). The checks allow 2e-8, 1e-7 and 1e-4.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import mathref

# section 7, the disk radii 0.5 (the project's choice, which the section states)
BASE = (5.0, 5.0)
LENGTHS = [4.2] * 6
CENTERS = np.array([(26.0, 10.0), (24.0, 17.0), (19.0, 23.0), (11.0, 27.0), (4.0, 28.5)])   # LM1..LM4, target
RADIUS = 0.5
ETA = [0.05, 0.05, 0.5, 0.06, 0.06]
XI, GAIN, TAU = 0.001, 0.05, 1e-5
THETA, PHIMAX = math.pi / 7, 8 * math.pi / 9
PHI0 = np.array([math.pi / 2, -5 * math.pi / 6, 7 * math.pi / 9, -7 * math.pi / 9, 7 * math.pi / 9, -7 * math.pi / 9])
T_FINAL = 500.0
RTOL, ATOL = 1e-12, 1e-14
AGREE = 2e-8    # armnav's default run against this reference (measured 3.1e-9)


def margins(phi):
    """Section 3: S_1 = phi_1 - theta, S_2 = pi - theta - |phi_1|, S_{i+1} = phimax - |phi_i|."""
    a = np.abs(phi)
    return np.concatenate([[phi[0] - THETA, math.pi - THETA - a[0]], PHIMAX - a[1:]])


def lyapunov(phi, p):
    """Eq. 8: L_p = C (xi + eta_p A_p + sum_k tau / S_k)."""
    x = mathref.positions(BASE, LENGTHS, phi)[-1]
    a = 0.5 * np.sum((x - CENTERS[p - 1]) ** 2)
    c = 0.5 * np.sum((x - CENTERS[-1]) ** 2)
    return c * (XI + ETA[p - 1] * a + np.sum(TAU / margins(phi)))


def gradient(phi, p):
    """Section 4: f_ip = G . J_i + C sum_k (-tau / S_k^2) dS_k/dphi_i, with
    G = (X - c_rho)(xi + eta_p A_p + sum tau / S) + C eta_p (X - c_p) and
    J_i = (-(y - P_{i-1,y}), x - P_{i-1,x}) (eq. 2)."""
    pts = mathref.positions(BASE, LENGTHS, phi)
    x = pts[-1]
    a = 0.5 * np.sum((x - CENTERS[p - 1]) ** 2)
    c = 0.5 * np.sum((x - CENTERS[-1]) ** 2)
    s = margins(phi)
    g = (x - CENTERS[-1]) * (XI + ETA[p - 1] * a + np.sum(TAU / s)) + c * ETA[p - 1] * (x - CENTERS[p - 1])
    levers = np.column_stack([-(x[1] - pts[:-1, 1]), x[0] - pts[:-1, 0]])
    ds = np.zeros((7, 6))             # dS_k / dphi_i
    ds[0, 0], ds[1, 0] = 1.0, -np.sign(phi[0])
    for i in range(1, 6):
        ds[i + 1, i] = -np.sign(phi[i])
    return levers @ g + c * ((-TAU / s**2) @ ds)


def solve():
    """Mode by mode to t = 500, the `reach` rule (section 5): p -> p + 1 when X enters disk p,
    located by the solver's event root-finding. -> (switch times, each mode's solution with
    its dense output)."""
    t, phi, p, switches, modes = 0.0, PHI0.copy(), 1, [], []
    while True:
        def rhs(_, y, p=p):
            return -GAIN * gradient(y, p)       # eq. 12

        def enters(_, y, p=p):
            return math.dist(mathref.positions(BASE, LENGTHS, y)[-1], CENTERS[p - 1]) - RADIUS
        enters.terminal, enters.direction = True, -1
        last = p == len(CENTERS)
        sol = solve_ivp(rhs, (t, T_FINAL), phi, method="LSODA", rtol=RTOL, atol=ATOL,
                        events=None if last else [enters], dense_output=True)
        assert sol.success, sol.message
        modes.append(sol)
        if last:
            return switches, modes
        assert sol.t_events[0].size, f"mode {p} never reached its landmark"
        t, phi = float(sol.t_events[0][0]), sol.y_events[0][0]
        switches.append(t)
        p += 1


def angles_at(reference, t):
    switches, modes = reference
    return modes[int(np.searchsorted(switches, t))].sol(t)


@pytest.fixture(scope="module")
def reference():
    return solve()


def test_the_hand_gradient_is_eq8s():
    rng = np.random.default_rng(4)
    for phi in [PHI0] + [PHI0 + rng.uniform(-0.2, 0.2, 6) for _ in range(3)]:
        for p in range(1, 6):
            fd = np.array([(lyapunov(phi + h, p) - lyapunov(phi - h, p)) / 2e-6 for h in 1e-6 * np.eye(6)])
            np.testing.assert_allclose(gradient(phi, p), fd, rtol=1e-6, atol=1e-9 * np.max(np.abs(fd)))


def test_reference_gives_math_md_numbers(reference):
    """MATH.md section 5's figures, from this reference alone."""
    switches, modes = reference
    phi = modes[-1].y[:, -1]
    np.testing.assert_allclose(switches, [0.32, 0.51, 0.54, 1.21], atol=0.01)
    x = mathref.positions(BASE, LENGTHS, phi)[-1]
    np.testing.assert_allclose(x, [4.016, 28.29], atol=0.005)
    assert math.dist(x, CENTERS[-1]) == pytest.approx(0.21, abs=0.005)   # MATH.md said 0.19 until this test
    assert np.all(margins(phi) > 0)


def test_armnav_paper_example_agrees_with_the_reference(reference, paper_reach):
    switches, modes = reference
    r = paper_reach
    assert r.status == "reached" and len(r.switch_times) == 4
    np.testing.assert_allclose(r.switch_times, switches, rtol=0, atol=AGREE)
    x = mathref.positions(BASE, LENGTHS, modes[-1].y[:, -1])[-1]
    assert r.t[-1] == T_FINAL
    np.testing.assert_allclose(r.final_end_effector, x, rtol=0, atol=AGREE)
    # along the way: the angles at instants of every mode
    for t in (0.1, 0.4, 0.52, 1.0, 5.0, 67.0, 300.0):
        np.testing.assert_allclose(r.at([t])[0], angles_at(reference, t), rtol=0, atol=1e-7)
    # the time the end effector enters the target disk, on the reference's dense output
    def gap(t):
        return math.dist(mathref.positions(BASE, LENGTHS, modes[-1].sol(t))[-1], CENTERS[-1]) - RADIUS
    t_in = brentq(gap, switches[-1], T_FINAL, xtol=1e-12)
    assert r.time_to_target == pytest.approx(t_in, abs=1e-4)


def test_paper_rule_parks_short_of_landmark_1(paper_rule):
    """Eq. 9's rule on delta = |X - X_0| never switches: mode 1 alone, run to t = 500, keeps
    |X - X_0| below delta_1 = |X_0 - c_1| and parks at L_1's local minimum (MATH.md section 5),
    where armnav's run stalls."""
    sol = solve_ivp(lambda _, y: -GAIN * gradient(y, 1), (0.0, T_FINAL), PHI0, method="LSODA", rtol=RTOL,
                    atol=ATOL, dense_output=True)
    x0 = mathref.positions(BASE, LENGTHS, PHI0)[-1]
    delta_1 = math.dist(x0, CENTERS[0])
    xs = np.array([mathref.positions(BASE, LENGTHS, sol.sol(t))[-1] for t in np.linspace(0, T_FINAL, 5001)])
    reach = np.max(np.hypot(*(xs - x0).T))
    assert reach < delta_1 and delta_1 == pytest.approx(13.6808, abs=1e-4) and reach == pytest.approx(13.6799, abs=2e-4)
    np.testing.assert_allclose(xs[-1], [25.9988, 10.0009], atol=2e-4)
    assert paper_rule.switch_times == []
    np.testing.assert_allclose(paper_rule.final_end_effector, xs[-1], rtol=0, atol=1e-6)
