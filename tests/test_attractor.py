"""The landmark-first attractor (issue #10 item 1, MATH.md section 9): with
``attractor = "landmark"`` mode p <= h uses L_p = A_p (xi + eta_p A_p + sum tau/S [+ B]),
the final mode is unchanged. Exact gradient and Hessian, the proof checks, every integrator."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import armnav
from armnav.core.kinematics import end_effector
from armnav.core.lyapunov import lyapunov, lyapunov_gradient, lyapunov_hessian, margins
from armnav.scenario.loading import from_dict
from armnav.scenario.schema import ScenarioError
from conftest import random_arm_model, random_scenario


def _landmark(model):
    return dataclasses.replace(model, attractor="landmark")


def _central(f, x, h=1e-6):
    return np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.size)])


def _with_attractor(sc, attractor="landmark"):
    return sc.replace(control=dataclasses.replace(sc.control, attractor=attractor))


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 9), st.integers(0, 2**32 - 1))
def test_gradient_and_hessian_match_central_differences(n, seed):
    m = _landmark(random_arm_model(np.random.default_rng(seed), n))
    phi = m.phi0
    for p in range(1, m.h + 2):
        g = lyapunov_gradient(m, p, phi)
        fd = _central(lambda y: lyapunov(m, p, y), phi)
        np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-6 * max(1.0, np.max(np.abs(g))))
        hess = lyapunov_hessian(m, p, phi)
        fdh = np.array([_central(lambda y: lyapunov_gradient(m, p, y)[i], phi) for i in range(n)])
        np.testing.assert_allclose(hess, fdh, rtol=1e-5, atol=1e-5 * max(1.0, np.max(np.abs(hess))))


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 8), st.integers(0, 2**32 - 1))
def test_the_formula_and_the_final_mode(n, seed):
    """L_p = A_p (xi + eta_p A_p + T) for p <= h, straight from eqs. (6)-(8); L_{h+1} unchanged."""
    base = random_arm_model(np.random.default_rng(seed), n)
    m = _landmark(base)
    phi = m.phi0
    x = end_effector(m.base, m.lengths, phi)
    big_t = float(np.sum(m.tau / margins(phi, m.theta, m.joint_max)))
    for p in range(1, m.h + 1):
        a = 0.5 * float(np.sum((x - m.centers[p - 1]) ** 2))
        assert lyapunov(m, p, phi) == pytest.approx(a * (m.xi + m.eta[p - 1] * a + big_t), rel=1e-12)
    p = m.h + 1
    assert lyapunov(m, p, phi) == lyapunov(base, p, phi)
    np.testing.assert_array_equal(lyapunov_gradient(m, p, phi), lyapunov_gradient(base, p, phi))


@settings(max_examples=8, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_runs_keep_the_proof(seed):
    """dL_p/dt <= 0 within every mode and D kept, on random scenarios (compiled)."""
    sc = _with_attractor(random_scenario(np.random.default_rng(seed), t_final=20.0))
    r = armnav.simulate(sc)
    assert r.method == "compiled"
    assert r.lyapunov_nonincreasing and r.domain_kept, r.message
    assert r.status != "failed", r.message


def test_paper_example_compiled_and_scipy_agree():
    """The independent check of MATH.md section 9: switches at t = 82.3, 166.7, 173.5, 211.7,
    ending at (4.021, 28.230), inside the target."""
    sc = _with_attractor(armnav.paper_example())
    rc = armnav.simulate(sc, method="compiled")
    rs = armnav.simulate(sc, method="scipy")
    assert rc.status == rs.status == "reached"
    np.testing.assert_allclose(rc.switch_times, [82.3, 166.7, 173.5, 211.7], atol=0.05)
    np.testing.assert_allclose(rc.switch_times, rs.switch_times, rtol=1e-5)
    np.testing.assert_allclose(rc.end_effector[-1], rs.end_effector[-1], atol=1e-5)
    np.testing.assert_allclose(rc.end_effector[-1], [4.021, 28.230], atol=1e-3)
    assert rc.summary()["attractor"] == "landmark"
    assert rc.proof_ok and rs.proof_ok


def test_rk4_and_obstacles_with_the_landmark_attractor():
    sc = _with_attractor(armnav.paper_example(t_final=3.0))
    r4 = armnav.simulate(sc, method="rk4", dt=0.002)
    rc = armnav.simulate(sc, method="compiled")
    assert r4.lyapunov_nonincreasing and r4.domain_kept
    np.testing.assert_allclose(r4.end_effector[-1], rc.end_effector[-1], atol=1e-3)
    ob = sc.replace(obstacles=(armnav.scenario.schema.Obstacle(center=(20.0, 12.0), radius=1.0),))
    rc, rs = armnav.simulate(ob, method="compiled"), armnav.simulate(ob, method="scipy")
    np.testing.assert_allclose(rc.end_effector[-1], rs.end_effector[-1], atol=1e-5)
    assert rc.clearance_kept and rc.proof_ok


def test_loader_validates_the_attractor():
    d = armnav.paper_example().to_dict()
    d["control"]["attractor"] = "landmark"
    assert from_dict(d).control.attractor == "landmark"
    assert "attractor = \"landmark\"" in from_dict(d).to_toml()
    for bad in ("Landmark", "nearest", 3):
        d["control"]["attractor"] = bad
        with pytest.raises(ScenarioError, match="control.attractor") as e:
            from_dict(d)
        assert "\n" not in str(e.value) and repr(bad) in str(e.value)
    assert armnav.paper_example().control.attractor == "target"


def test_cli_rejects_an_unknown_attractor(tmp_path, capsys):
    from conftest import run_cli
    text = armnav.paper_example().to_toml().replace('attractor = "target"', 'attractor = "moon"')
    path = tmp_path / "bad.toml"
    path.write_text(text)
    out = tmp_path / "out"
    code, _, err = run_cli(["run", str(path), "--out", str(out)], capsys)
    assert code == 2 and "control.attractor" in err and "'moon'" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()
