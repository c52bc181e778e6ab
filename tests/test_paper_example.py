"""The paper's Sec. VI example, against the numbers MATH.md section 5 gives."""

import math
import re

import numpy as np
import pytest

import armnav


def test_reach_rule_visits_all_landmarks_and_reaches_target(paper_reach):
    r = paper_reach
    assert r.status == "reached", r.message
    np.testing.assert_allclose(r.switch_times, [0.32, 0.51, 0.54, 1.21], atol=0.01)
    x = r.final_end_effector
    np.testing.assert_allclose(x, [4.016, 28.29], atol=0.01)
    assert math.dist(x, (4.0, 28.5)) < 0.5
    assert r.t[-1] == pytest.approx(500.0)
    assert list(np.unique(r.mode)) == [1, 2, 3, 4, 5]
    assert r.lyapunov_nonincreasing and r.domain_kept and r.min_margin > 0
    assert r.time_to_target is not None and r.switch_times[-1] < r.time_to_target < 500


def test_switches_are_located_on_the_disk_edges(paper, paper_reach):
    """Switch instants come from root-finding: X is on disk p's boundary at switch p."""
    r = paper_reach
    phi = r.at(r.switch_times)
    x = armnav.core.kinematics.end_effector(np.array(paper.arm.base), np.array(paper.arm.lengths), phi)
    for p, xp in enumerate(x):
        c = paper.landmarks[p].center
        assert math.dist(xp, c) == pytest.approx(0.5, abs=1e-7)


def test_paper_rule_stalls_in_mode_1_next_to_landmark_1(paper_rule):
    r = paper_rule
    assert r.status == "stalled", r.message
    assert r.switch_times == []
    assert r.stall["mode"] == 1 and r.stall["landmark"] == 1
    assert 1.0 < r.stall["t"] < 3.0
    np.testing.assert_allclose(r.final_end_effector, [25.9988, 10.0009], atol=2e-4)
    x0 = armnav.paper_example().start_point()
    assert math.dist(r.final_end_effector, x0) == pytest.approx(13.6799, abs=2e-4)
    assert "mode 1" in r.message and "landmark LM1" in r.message
    assert r.lyapunov_nonincreasing and r.domain_kept


def test_paper_rule_can_end_a_stall_early(paper):
    from dataclasses import replace
    sc = paper.replace(control=replace(paper.control, switching="paper"),
                       simulation=replace(paper.simulation, stop_on_stall=True))
    r = armnav.simulate(sc)
    assert r.status == "stalled"
    assert r.t[-1] < 20


def test_t_eval_gives_samples_exactly_there(paper, paper_reach):
    times = np.array([0.0, 0.1, 0.3209, 0.6, 2.0, 100.0, 500.0])
    r = armnav.simulate(paper, t_eval=times)
    np.testing.assert_array_equal(r.t, times)
    assert list(r.mode) == [1, 1, 1, 4, 5, 5, 5]
    full = paper_reach
    np.testing.assert_allclose(r.end_effector[-1], full.end_effector[-1], rtol=1e-9)
    np.testing.assert_allclose(r.switch_times, full.switch_times, rtol=1e-12)


def test_evaluation_count_is_capped(paper_reach):
    # MATH.md section 6: stiff methods need 1.5-3 thousand evaluations on this example
    assert paper_reach.nfev < 5000


def test_result_arrays_are_consistent(paper, paper_reach):
    r = paper_reach
    k = len(r.t)
    assert r.angles.shape == (k, 6) and r.end_effector.shape == (k, 2)
    assert r.mode.shape == r.lyapunov.shape == r.margin.shape == (k,)
    assert np.all(np.diff(r.t) > 0) and r.t[0] == 0.0
    assert np.all(np.diff(r.mode) >= 0)
    pts = r.joint_positions()
    np.testing.assert_allclose(pts[:, -1, :], r.end_effector)
    np.testing.assert_allclose(pts[:, 0, :], np.broadcast_to(paper.arm.base, (k, 2)))


def test_start_inside_landmarks_switches_at_once(paper):
    """Forward-only cascade: a start already inside landmark 1 (and 2) switches at t = 0."""
    from armnav.scenario.schema import Landmark
    x0 = paper.start_point()
    lms = (Landmark(x0, 0.5, 0.05), Landmark((x0[0] + 0.1, x0[1]), 0.5, 0.05)) + paper.landmarks[1:]
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = paper.replace(landmarks=lms, simulation=paper.simulation.__class__(t_final=3.0))
    r = armnav.simulate(sc)
    assert r.switch_times[:2] == [0.0, 0.0]
    assert r.mode[0] == 3
    assert len(r.switch_times) == 5


def test_joint_sliding_along_zero_does_not_stall_the_integrator(paper):
    """A pose whose joint 6 ends up pressed to phi_6 = 0 (where d|phi|/dphi jumps): before
    |phi| was smoothed within 1e-9 of 0 every integrator chattered there (10^6+ steps)."""
    from dataclasses import replace
    phi = (1.4429652593725941, -0.21915455272512707, 1.1581300043795215, 1.9945853884265188,
           -0.10976731068903867, 2.3641530834354616)
    with pytest.warns(armnav.OrderingWarning):
        sc = paper.replace(arm=replace(paper.arm, initial_angles=phi))
    for method in ("scipy", "auto"):
        r = armnav.simulate(sc, method=method, t_final=100.0)
        assert r.status == "stalled" and r.stall["mode"] == 1, r.message
        assert r.nfev < 20000, (method, r.nfev)
        np.testing.assert_allclose(r.final_end_effector, [20.4943, 9.75599], atol=1e-4)
        assert r.lyapunov_nonincreasing and r.domain_kept


@pytest.mark.parametrize("phi,reason", [
    ((2.2247209948217117, 1.6890717392962311, 0.0840615238640261, -1.174890912629555, -2.4467140095977165,
      -0.6397279410637453), "it went to the target instead"),
    ((1.4429652593725941, -0.21915455272512707, 1.1581300043795215, 1.9945853884265188, -0.10976731068903867,
      2.3641530834354616), "joint 3 is pressed against its limit, S_4 = phimax_3 - |phi_3|"),
])
def test_stall_messages_say_why(paper, phi, reason):
    from dataclasses import replace
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = paper.replace(arm=replace(paper.arm, initial_angles=phi))
    r = armnav.simulate(sc, t_final=20.0)
    assert r.status == "stalled" and r.stall["mode"] == 1
    assert reason in r.message and r.stall["reason"].startswith(reason[:20])


def test_paper_rule_stall_names_the_local_minimum(paper_rule):
    assert "L_1 has a local minimum there" in paper_rule.message
    # the speed is the end effector's, with its unit (the report's peak joint speed is in rad/s)
    assert re.search(r"the end effector moved at up to [0-9.e+]+ length units per unit time", paper_rule.message)


# The paper example bit for bit (armnav run, armnav.paper_example()): sha256 of the float64 bytes
# of t, the angles and L, with its evaluation counts. A change that moves any floating-point
# operation (reordered sums, another formula, fastmath) changes them; one that only restructures
# the compiled code (calls, inlining, records) must not. The last bits also come from the C
# library's cos, sin and pow: where they differ and so does the libm's fingerprint below, the check is
# skipped (the same bits pass on any machine).
PAPER_BITS = "d047483d2456dd50874386101e09e3be5230ad092f1892e69e573597f4ae375c"
PAPER_EVALS = (4592, 758)
LIBM_FINGERPRINT = "6aefa7cab3d39468dc9e70d31dc82c95424b5f74e2211b161933c842fc195ad9"


def _sha256(*arrays):
    import hashlib
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()


def _libm_fingerprint():
    xs = np.linspace(-20.0, 20.0, 20001)
    ps = np.geomspace(1e-6, 1e3, 20001)
    return _sha256([math.cos(x) for x in xs], [math.sin(x) for x in xs], [p ** -0.25 for p in ps])


def test_paper_example_is_bit_identical(paper_reach):
    r = paper_reach
    assert (r.nfev, r.njev) == PAPER_EVALS
    bits = _sha256(r.t, r.angles, r.lyapunov)
    if bits != PAPER_BITS and _libm_fingerprint() != LIBM_FINGERPRINT:
        pytest.skip("another C library's cos/sin/pow: the last bits may differ")
    assert bits == PAPER_BITS
