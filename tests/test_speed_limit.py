"""Joint speed limits (issue #4 part 1, MATH.md section 8): one factor s in (0, 1] on all v_i.

Checks: no |dphi_i/dt| exceeds its limit (from the right-hand side at the recorded samples
and by finite differences of the dense output), the path is the unlimited run's path (same
switch points, points on the other's polyline), the proof still holds, the run is slower,
and the Jacobian of the scaled right-hand side is exact.
"""

import math

import numpy as np
import pytest

import armnav
from armnav.core.closed_loop import ModeDynamics
from armnav.core.kinematics import joint_positions
from armnav.run.model import Model
from armnav.core.clearance import distances
from armnav.scenario.loading import from_dict
from armnav.scenario.schema import Control
from armnav.scenario.examples import paper_example
from armnav.core.speed_limit import limited_jacobian, limited_velocity, speed_scale

LIMIT = 1.0   # rad per unit time; the unlimited example peaks near 1.4e3


def _limited(vmax, sc=None):
    sc = paper_example() if sc is None else sc
    return sc.replace(control=Control(xi=0.001, gain=0.05, tau=1e-5, max_joint_speed=vmax))


@pytest.fixture(scope="module")
def free(paper_reach):
    return paper_reach   # the paper example without a limit


@pytest.fixture(scope="module")
def slow():
    return armnav.simulate(_limited(LIMIT))


def _dense_path(result, per_step=16):
    """End-effector positions on a grid that subdivides every integrator step."""
    t = result.t
    ts = (t[:-1, None] + np.diff(t)[:, None] * np.linspace(0, 1, per_step, endpoint=False)).ravel()
    ts = np.append(ts, t[-1])
    arm = result.scenario.arm
    return ts, joint_positions(np.array(arm.base), np.array(arm.lengths), result.at(ts))[:, -1]


def _gap_to_polyline(polyline, points, chunk=100):
    """Distance from each point to the polyline (N+1, 2), exact, in chunks to bound memory."""
    return np.concatenate([np.min(distances(polyline, points[i:i + chunk]), axis=0)
                           for i in range(0, len(points), chunk)])


def _ee(result, t):
    arm = result.scenario.arm
    return joint_positions(np.array(arm.base), np.array(arm.lengths), result.at([t])[0])[-1]


def test_scale_factor():
    v = np.array([3.0, -8.0, 1.0])
    assert speed_scale(v, np.array([10.0, 10.0, 10.0])) == (1.0, -1)
    s, i = speed_scale(v, np.array([10.0, 4.0, 10.0]))
    assert (s, i) == (0.5, 1)
    assert np.allclose(limited_velocity(v, np.array([10.0, 4.0, 10.0])), [1.5, -4.0, 0.5])
    assert limited_velocity(v, None) is v
    assert speed_scale(np.zeros(3), np.ones(3)) == (1.0, -1)


@pytest.mark.parametrize("seed", range(5))
def test_scaled_jacobian_is_exact(seed):
    rng = np.random.default_rng(seed)
    sc = paper_example()
    model = Model.from_scenario(sc)
    phi = model.phi0 + rng.uniform(-0.2, 0.2, model.n)
    dyn = ModeDynamics(model, int(rng.integers(1, model.h + 2)))
    v = dyn.velocity(phi)
    lim = Model.from_scenario(_limited(0.2 * float(np.max(np.abs(v)))))   # s well below 1
    dyn_l = ModeDynamics(lim, dyn.p)
    assert speed_scale(v, lim.vmax)[0] < 0.5
    jac = dyn_l.jac(0.0, phi)
    fd = np.empty_like(jac)
    for j in range(model.n):
        e = np.zeros(model.n)
        e[j] = 1e-7
        fd[:, j] = (dyn_l.fun(0, phi + e) - dyn_l.fun(0, phi - e)) / 2e-7
    assert np.max(np.abs(jac - fd)) <= 1e-5 * np.max(np.abs(fd))
    # without an active limit the Jacobian is the unscaled one
    assert np.array_equal(limited_jacobian(v, jac, None), jac)


def test_no_joint_exceeds_its_limit(free, slow):
    assert free.max_joint_speed > 100 * LIMIT            # the limit does bind
    assert slow.max_joint_speed <= LIMIT * (1 + 1e-12)
    # from the right-hand side at every recorded sample
    model = Model.from_scenario(slow.scenario)
    speeds = np.array([np.abs(ModeDynamics(model, int(p)).fun(0, y)) for p, y in zip(slow.mode, slow.angles)])
    assert np.max(speeds) <= LIMIT * (1 + 1e-12)
    assert np.max(speeds) >= LIMIT * (1 - 1e-9)          # ... and it is reached: s < 1 early on
    # by finite differences of the dense output, where the motion is fastest
    ts = np.linspace(0.0, 15.0, 150001)
    fd = np.abs(np.diff(slow.at(ts), axis=0)) / np.diff(ts)[:, None]
    assert np.max(fd) <= LIMIT * (1 + 1e-3)              # dense output error, well under tolerance


@pytest.mark.slow
def test_path_is_the_unlimited_path(free, slow):
    _, p_free = _dense_path(free, per_step=8)
    _, p_slow = _dense_path(slow)
    # every point of the limited path lies on the unlimited path's polyline
    gap = _gap_to_polyline(p_free, p_slow[::10])
    assert np.max(gap) < 1e-4, np.max(gap)
    # same number of switches, at the same points of the plane
    assert len(slow.switch_times) == len(free.switch_times) == 4
    for a, b in zip(free.switch_times, slow.switch_times):
        assert np.linalg.norm(_ee(free, a) - _ee(slow, b)) < 1e-5
    # the final points: the same path, slightly behind (less time left for the slow approach)
    assert np.linalg.norm(free.final_end_effector - slow.final_end_effector) < 1e-3
    assert slow.status == free.status == "reached"


def test_only_the_timing_changes(free, slow):
    assert all(b > a for a, b in zip(free.switch_times, slow.switch_times))
    assert slow.time_to_target > free.time_to_target
    assert slow.summary()["time_to_target"] == pytest.approx(slow.time_to_target)
    assert slow.proof_ok and slow.lyapunov_nonincreasing and slow.domain_kept
    s = slow.summary()
    assert s["max_joint_speed"] <= LIMIT * (1 + 1e-12) and s["joint_speed_limit"] == LIMIT
    assert free.summary()["joint_speed_limit"] is None
    assert "limit 1" in slow.report() and "peak joint speed" in free.report()


def test_per_joint_limits():
    vmax = (3.0, 3.0, 3.0, 3.0, 3.0, 0.5)
    r = armnav.simulate(_limited(list(vmax)), t_final=3.0)
    model = Model.from_scenario(r.scenario)
    assert np.allclose(model.vmax, vmax)
    speeds = np.array([np.abs(ModeDynamics(model, int(p)).fun(0, y)) for p, y in zip(r.mode, r.angles)])
    assert np.all(speeds <= np.array(vmax) * (1 + 1e-12))
    assert np.max(speeds[:, -1]) == pytest.approx(0.5, rel=1e-9)    # joint 6 is the one that binds


def test_rk4_honours_the_limit():
    r = armnav.simulate(_limited(LIMIT), method="rk4", dt=0.01, t_final=2.0)
    fd = np.abs(np.diff(r.angles, axis=0)) / np.diff(r.t)[:, None]
    assert np.max(fd) <= LIMIT * (1 + 1e-6)


def test_model_flags_extras():
    assert Model.from_scenario(_limited(2.0)).has_extras
    assert Model.from_scenario(paper_example()).vmax is None


@pytest.mark.parametrize("value, words", [
    (0, "`control.max_joint_speed` must be > 0, got 0.0"),
    (-1.0, "`control.max_joint_speed` must be > 0"),
    (math.inf, "`control.max_joint_speed` must be finite"),
    ("fast", "`control.max_joint_speed` must be a number, got 'fast'"),
    (True, "`control.max_joint_speed` must be a number"),
    ([1.0, 1.0], "`control.max_joint_speed` must have 6 entries for a 6-link arm, got 2"),
    ([1.0, 1.0, 1.0, 1.0, 1.0, 0.0], "`control.max_joint_speed[5]` must be > 0"),
])
def test_bad_limits_name_the_field(value, words):
    d = paper_example().to_dict()
    d["control"]["max_joint_speed"] = value
    with pytest.raises(armnav.ScenarioError) as err:
        from_dict(d)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_toml_round_trip_with_limits(tmp_path):
    for vmax in (2.5, (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)):
        sc = _limited(vmax)
        path = tmp_path / "s.toml"
        path.write_text(sc.to_toml())
        back = armnav.load_scenario(path)
        assert back == sc and back.control.max_joint_speed == vmax
    d = paper_example().to_dict()
    d["control"]["max_speed"] = 1.0
    with pytest.raises(armnav.ScenarioError, match="unknown key `control.max_speed`"):
        from_dict(d)
