"""Joint speed limits (MATH.md section 8) on the compiled Rodas4 path, against the SciPy path.

The kernel scales v by s = min(1, min_i vmax_i / |v_i|) and, where s < 1 with active joint a,
solves with the exact Jacobian s (J - v J_a / v_a): the unlimited matrix with the gains
scaled by s, plus a rank-1 term by Sherman-Morrison.
"""

import numpy as np
import pytest

import armnav
from armnav.core.closed_loop import ModeDynamics
from armnav.scenario.families import long_arm
from armnav.integrators import _rodas_kernel as K
from armnav.integrators.compiled import mode_params, supports
from armnav.terms import compose as C
from armnav.run.model import Model
from armnav.scenario.schema import Control, Obstacle
from armnav.core.speed_limit import speed_scale

from test_compiled import _agree, _pieces, _scenario

TIGHT = dict(rtol=1e-10, atol=1e-12)


def _limited(vmax, sc=None):
    sc = armnav.paper_example() if sc is None else sc
    c = sc.control
    return sc.replace(control=Control(xi=c.xi, gain=c.gain, tau=c.tau, switching=c.switching, max_joint_speed=vmax))


def _within(result, vmax):
    vmax = np.broadcast_to(np.asarray(vmax, float), (result.angles.shape[1],))
    assert result.max_joint_speed <= float(np.max(vmax)) * (1 + 1e-6)
    model = Model.from_scenario(result.scenario)
    speeds = np.array([np.abs(ModeDynamics(model, int(p)).velocity(y)) for p, y in zip(result.mode, result.angles)])
    assert np.all(speeds <= vmax * (1 + 1e-6))
    # the kernel's peak is the NumPy one at the same samples
    assert result.max_joint_speed == pytest.approx(float(np.max(speeds)), rel=1e-12)


@pytest.fixture(scope="module")
def paper_pair():
    sc = _limited(1.0)
    return armnav.simulate(sc), armnav.simulate(sc, method="scipy")


def test_auto_runs_speed_limits_compiled(paper_pair):
    assert supports(_limited(1.0)) is None
    a, b = paper_pair
    assert a.method == "compiled" and b.method == "scipy"


def test_paper_example_limit_1_agrees_with_scipy(paper_pair):
    a, b = paper_pair   # default rtol 1e-8, atol 1e-10
    _agree(a, b)
    assert a.status == "reached" and a.proof_ok and a.domain_kept
    _within(a, 1.0)
    assert a.max_joint_speed >= 1.0 * (1 - 1e-9)   # the limit binds
    assert a.time_to_target == pytest.approx(b.time_to_target, rel=1e-5)


@pytest.mark.parametrize("vmax", [0.2, [3.0, 3.0, 3.0, 3.0, 3.0, 0.5]])
def test_paper_example_other_limits_agree_with_scipy(vmax):
    sc = _limited(vmax)
    a, b = armnav.simulate(sc), armnav.simulate(sc, method="scipy")
    assert a.method == "compiled"
    _agree(a, b)
    assert a.status == "reached" and a.proof_ok
    _within(a, vmax)


def test_evaluation_count_is_capped(paper_pair):
    a, _ = paper_pair
    # ~7.5e3 evaluations and ~1.2e3 Jacobians (the kinks of s where the active joint
    # changes cost rejected steps); the unlimited run needs < 5e3
    assert a.nfev < 10000
    assert a.njev < 1600


def test_long_arm_structured_path_with_a_limit_agrees_with_scipy():
    sc = _limited(2.0, long_arm(24, t_final=5.0))     # unlimited peak ~1.4e3
    assert sc.arm.lengths.__len__() > K.DENSE_MAX
    a = armnav.simulate(sc, method="compiled", **TIGHT)
    b = armnav.simulate(sc, method="scipy", **TIGHT)
    _agree(a, b)
    _within(a, 2.0)
    assert a.max_joint_speed >= 2.0 * (1 - 1e-9)


# (seed, t_final): 2 switches; 2 switches under the paper rule; a switch, then a stall (the
# stall event on the limited |dX/dt|)
@pytest.mark.parametrize("seed, t_final", [(100, 3.0), (101, 10.0), (104, 10.0)])
def test_random_scenarios_with_limits_agree_with_scipy(seed, t_final):
    rng = np.random.default_rng(seed)
    sc = _scenario(rng, int(rng.integers(2, 9)), switching="reach" if seed % 2 == 0 else "paper", t_final=t_final)
    free = armnav.simulate(sc, method="compiled", **TIGHT)
    n = len(sc.arm.lengths)
    vmax = list(np.round(rng.uniform(0.2, 0.6, n) * free.max_joint_speed, 6))   # binds
    sc = _limited(vmax, sc)
    a = armnav.simulate(sc, method="compiled", **TIGHT)
    b = armnav.simulate(sc, method="scipy", **TIGHT)
    _agree(a, b)
    _within(a, vmax)
    assert a.switch_times
    if seed == 104:
        assert a.status == "stalled"


@pytest.mark.parametrize("n", [6, 25, 200])
def test_limited_solve_is_exact(n):
    """(I/(h gamma) - J_lim) x = b: prepare with gains s g, then Sherman-Morrison, dense and
    structured, against NumPy on ModeDynamics.jac (the exact limited Jacobian)."""
    rng = np.random.default_rng(11 * n)
    sc = _scenario(rng, n)
    model = Model.from_scenario(sc)
    phi = model.phi0
    v = ModeDynamics(model, 1).velocity(phi)
    vmax = rng.uniform(0.1, 0.5, n) * np.max(np.abs(v))
    lim = Model.from_scenario(_limited(list(vmax), sc))
    dyn = ModeDynamics(lim, 1)
    s_ref, a_ref = speed_scale(v, lim.vmax)
    assert s_ref < 0.6
    prm, jx, jy, rj, tj, w, cdt, hx = _pieces(model, 1, phi)
    f = np.empty(n)
    ws = [np.empty(n + 1), np.empty(n + 1), np.zeros(n), np.zeros(0), np.zeros((2, n + 1))]
    _, speed, _, vm, _, s, a = C.rhs_facts(0.0, phi, prm, model.fixed, model.jt, *model.term_params, model.gain,
                                           lim.vmax, *ws, f)
    hmat = np.empty((n, n))
    C.hessian(model.jt, jx, jy, rj, tj, w, cdt, hx, hmat)
    assert a == a_ref and s == pytest.approx(s_ref, rel=1e-13)
    np.testing.assert_allclose(f, dyn.velocity(phi), rtol=1e-13, atol=0)
    assert speed == pytest.approx(dyn.end_effector_speed(phi), rel=1e-12)
    assert vm == pytest.approx(float(np.max(np.abs(dyn.velocity(phi)))), rel=1e-15)
    jac = dyn.jac(0.0, phi)
    b = rng.normal(size=n)
    for structured in ([False, True] if n <= K.DENSE_MAX else [True]):
        for h in (1e-4, 1e-1, 10.0):
            ref = np.linalg.solve(np.eye(n) / (h * K.RODAS4.gamma) - jac, b)
            nd = 1 if structured else n
            mat, piv = np.empty((nd, nd)), np.empty(nd, np.int64)
            dl, d, du, du2 = np.empty(n - 1), np.empty(n), np.empty(n - 1), np.empty(max(n - 2, 1))
            ipiv, u, z = np.empty(n, np.int64), np.empty((4, n)), np.empty((4, n))
            cap, cpiv, tmp, y4 = np.empty((4, 4)), np.empty(4, np.int64), np.empty(n), np.empty(4)
            geff = s * model.gain
            K.prepare(structured, h * K.RODAS4.gamma, geff, jx, jy, rj, tj, w, cdt, hx, hmat, mat, piv, dl, d, du, du2,
                      ipiv, u, z, cap, cpiv)
            q, wr = np.empty(n), np.empty(n)
            den = K.limit_prepare(structured, s, a, f, model.gain, geff, model.jt, jx, jy, rj, tj, w, cdt, hx, hmat,
                                  mat, piv,
                                  dl, d, du, du2, ipiv, z, cap, cpiv, tmp, y4, np.empty(n), q, wr)
            out = np.empty(n)
            K.solve(structured, geff, jx, jy, rj, tj, mat, piv, dl, d, du, du2, ipiv, z, cap, cpiv, b, out,
                    tmp, y4)
            K.limit_correct(q, wr, den, out)
            # backward error (the limited matrix reaches cond ~1e11 at n = 200, h = 10, so the
            # forward error of either solve can be ~1e-8), and forward error where well-conditioned
            m = np.eye(n) / (h * K.RODAS4.gamma) - jac
            inf = np.inf
            assert np.linalg.norm(m @ out - b, inf) <= 1e-13 * np.linalg.norm(m, inf) * np.linalg.norm(out, inf)
            if np.linalg.cond(m) < 1e7:
                np.testing.assert_allclose(out, ref, rtol=1e-8, atol=1e-10 * np.max(np.abs(ref)))


def test_obstacles_with_a_speed_limit_run_compiled():
    sc = _limited(1.0, armnav.paper_example(t_final=2.0))
    sc = sc.replace(obstacles=(Obstacle(center=(20.0, 12.0), radius=1.0),))
    assert supports(sc) is None
    r = armnav.simulate(sc)
    assert r.method == "compiled"
    ref = armnav.simulate(sc, method="scipy")
    assert r.status == ref.status and len(r.switch_times) == len(ref.switch_times)
    np.testing.assert_allclose(r.switch_times, ref.switch_times, rtol=1e-5)
    np.testing.assert_allclose(r.end_effector[-1], ref.end_effector[-1], atol=1e-5)
    assert r.max_joint_speed <= 1.0 + 1e-9 and r.clearance_kept


@pytest.mark.parametrize("name", ["paper.toml", "speed_limit.toml"])
def test_a_mode_run_in_chunks_is_the_mode_run_at_once(name):
    """The compiled integrator resumes each chunk of steps where the last one stopped (the
    kernel's MAX_STEPS status), bit for bit: the speed limit's scaled gains are the Jacobian
    point's own at every step, not left over from an earlier step where the limit bound (a
    chunk starts with the unscaled ones)."""
    from pathlib import Path

    from armnav.integrators import DiskGap, Domain
    from armnav.integrators import compiled
    sc = armnav.load_scenario(Path(__file__).parents[1] / "examples" / name)
    model = Model.from_scenario(sc)
    dyn = ModeDynamics(model, 1)
    events = [Domain(), DiskGap(*sc.landmarks[0].center, sc.landmarks[0].radius)]
    opts = {"rtol": 1e-8, "atol": 1e-10}
    whole = compiled.integrate(dyn, 0.0, model.phi0, 2.0, events, opts)
    parts = compiled.integrate(dyn, 0.0, model.phi0, 2.0, events, dict(opts, chunk_steps=3))
    assert len(whole.t) > 20
    assert np.array_equal(whole.t, parts.t) and np.array_equal(whole.y, parts.y)
    assert whole.event_times == parts.event_times   # (each chunk evaluates its start again: nfev differs)
