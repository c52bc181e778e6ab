"""Sec. V on random scenarios: L_p never rises within a mode and the arm stays inside D."""

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

import armnav
from armnav.core.lyapunov import lyapunov
from armnav.run.model import Model
from conftest import random_scenario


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
    # independent recomputation of L_p along the run
    m = Model.from_scenario(sc)
    lyap = np.array([lyapunov(m, p, y) for p, y in zip(r.mode, r.angles)])
    np.testing.assert_allclose(lyap, r.lyapunov, rtol=1e-12)
    for p in np.unique(r.mode):
        seg = lyap[r.mode == p]
        assert np.all(np.diff(seg) <= 1e-6 * np.abs(seg[:-1]))


def test_lyapunov_check_can_fail():
    """The check itself must catch a rise: feed it one."""
    from armnav.run.outcome import _lyapunov_check
    assert _lyapunov_check(np.array([3.0, 2.0, 2.5]), np.array([1, 1, 1])) > 0.2
    assert _lyapunov_check(np.array([3.0, 2.0, 2.5]), np.array([1, 1, 2])) == 0.0
