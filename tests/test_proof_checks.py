"""Sec. V on random scenarios: L_p never rises within a mode and the arm stays inside D."""

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

import armnav
from conftest import random_scenario

import mathref


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**32 - 1), st.sampled_from(["reach", "paper"]))
def test_lyapunov_nonincreasing_and_domain_kept(seed, rule):
    rng = np.random.default_rng(seed)
    sc = random_scenario(rng, t_final=3.0, switching="reach")
    if rule == "paper" and sc.ordering_violation() is None:
        from dataclasses import replace
        sc = sc.replace(control=replace(sc.control, switching="paper"))
    r = armnav.simulate(sc)
    assert r.status in ("reached", "stalled", "timeout"), r.message
    assert r.domain_kept and np.all(r.margin > 0)
    assert r.lyapunov_nonincreasing, r.lyapunov_max_rise
    # L_p and the margins along the run, recomputed from the scenario by MATH.md's formulas
    # (tests/mathref.py: eq. 1, eq. 8, section 9's soft |phi|; no armnav math)
    arm, ctl = sc.arm, sc.control
    centers = [d.center for d in sc.landmarks] + [sc.target.center]
    eta = [d.eta for d in sc.landmarks] + [sc.target.eta]
    lyap, low = [], []
    for p, y in zip(r.mode, r.angles):
        s = mathref.margins(y, arm.link1_limit, [arm.joint_max] * (arm.n - 1))
        x = mathref.positions(arm.base, arm.lengths, y)[-1]
        lyap.append(mathref.lyapunov(x, p, centers, eta, ctl.xi, ctl.tau, s))
        low.append(np.min(s))
    lyap = np.array(lyap)
    np.testing.assert_allclose(lyap, r.lyapunov, rtol=1e-11)
    np.testing.assert_allclose(low, r.margin, rtol=1e-11)
    for p in np.unique(r.mode):
        seg = lyap[r.mode == p]
        assert np.all(np.diff(seg) <= 1e-6 * np.abs(seg[:-1]))


def test_lyapunov_check_can_fail():
    """The check itself must catch a rise: feed it one."""
    from armnav.run.outcome import _lyapunov_check
    assert _lyapunov_check(np.array([3.0, 2.0, 2.5]), np.array([1, 1, 1])) > 0.2
    assert _lyapunov_check(np.array([3.0, 2.0, 2.5]), np.array([1, 1, 2])) == 0.0
