"""The compiled Rodas4 path against the SciPy reference, and its own parts."""

import math
import warnings

import numpy as np
import pytest

import armnav
from armnav.scenario.families import long_arm
from armnav.integrators import _rodas_kernel as K
from armnav.integrators.compiled import mode_params, supports
from armnav.terms import compose as C
from armnav.core.lyapunov import lyapunov_gradient, lyapunov_hessian
from armnav.run.model import Model
from armnav.scenario.schema import Arm, Control, Landmark, Scenario, Simulation

REL = 1e-6   # agreement asked of the two paths: switch times and final positions


def _scenario(rng, n, switching="reach", t_final=3.0):
    """A random valid scenario: reachable landmarks at increasing distance from X_0."""
    lengths = rng.uniform(1.0, 3.0, n)
    theta = rng.uniform(0.2, 0.5)
    jm = rng.uniform(2.0, 3.0)
    phi = [rng.uniform(theta + 0.2, math.pi - theta - 0.2)] + list(rng.uniform(-0.8, 0.8, n - 1) * jm)
    arm = Arm(base=(0.0, 0.0), lengths=tuple(lengths), initial_angles=tuple(phi), link1_limit=theta, joint_max=jm)
    heads = np.cumsum(phi)
    x0 = np.array([np.sum(lengths * np.cos(heads)), np.sum(lengths * np.sin(heads))])
    total = float(np.sum(lengths))
    centers = []
    for _ in range(int(rng.integers(1, 4))):
        r, a = rng.uniform(0.3, 0.85) * total, rng.uniform(0.25 * math.pi, 0.75 * math.pi)
        centers.append(np.array([r * math.cos(a), r * math.sin(a)]))
    centers.sort(key=lambda c: float(np.hypot(*(c - x0))))
    disks = [Landmark(tuple(c), 0.3, float(rng.uniform(0.05, 0.5))) for c in centers]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return Scenario(arm=arm, landmarks=tuple(disks[:-1]), target=disks[-1],
                        control=Control(xi=0.01, gain=float(rng.uniform(0.01, 0.1)), tau=1e-4, switching=switching),
                        simulation=Simulation(t_final=t_final))


def _agree(a, b, rel=REL):
    assert a.status == b.status, (a.message, b.message)
    assert len(a.switch_times) == len(b.switch_times)
    np.testing.assert_allclose(a.switch_times, b.switch_times, rtol=rel, atol=0)
    scale = max(1.0, float(np.max(np.abs(b.final_end_effector))))
    np.testing.assert_allclose(a.final_end_effector, b.final_end_effector, rtol=0, atol=rel * scale)
    assert a.t[-1] == pytest.approx(b.t[-1], rel=rel)


@pytest.fixture(scope="module")
def paper_compiled():
    return armnav.simulate(armnav.paper_example(), method="compiled")


@pytest.fixture(scope="module")
def paper_scipy():
    return armnav.simulate(armnav.paper_example(), method="scipy")


def test_auto_uses_the_compiled_path(paper_compiled):
    assert supports(armnav.paper_example()) is None
    r = armnav.simulate(armnav.paper_example(), t_final=1.0)
    assert r.method == "compiled"


def test_paper_example_agrees_with_scipy(paper_compiled, paper_scipy):
    # both at the scenario's default rtol 1e-8, atol 1e-10
    _agree(paper_compiled, paper_scipy)
    assert paper_compiled.status == "reached"
    assert paper_compiled.proof_ok
    assert paper_compiled.time_to_target == pytest.approx(paper_scipy.time_to_target, rel=1e-5)


def test_paper_rule_stall_agrees_with_scipy():
    sc = armnav.paper_example().replace(control=Control(xi=0.001, gain=0.05, tau=1e-5, switching="paper"))
    a, b = armnav.simulate(sc, method="compiled"), armnav.simulate(sc, method="scipy")
    _agree(a, b)
    assert a.status == "stalled" and a.stall["mode"] == 1
    np.testing.assert_allclose(a.final_end_effector, [25.9988, 10.0009], atol=2e-4)
    assert a.stall["t"] == pytest.approx(b.stall["t"], rel=1e-3)


@pytest.mark.parametrize("seed", range(6))
def test_random_scenarios_agree_with_scipy(seed):
    rng = np.random.default_rng(100 + seed)
    sc = _scenario(rng, int(rng.integers(2, 9)), switching="reach" if seed % 2 == 0 else "paper")
    a = armnav.simulate(sc, method="compiled", rtol=1e-10, atol=1e-12)
    b = armnav.simulate(sc, method="scipy", rtol=1e-10, atol=1e-12)
    _agree(a, b)


def test_evaluation_count_is_capped(paper_compiled):
    # 6 evaluations per Rodas4 step; LSODA needs ~2500 on this example
    assert paper_compiled.nfev < 5000
    assert paper_compiled.njev < 1000


def test_t_eval_and_dense_output(paper_compiled):
    times = np.array([0.0, 0.1, 0.3209, 0.6, 2.0, 100.0, 500.0])
    r = armnav.simulate(armnav.paper_example(), t_eval=times, method="compiled")
    np.testing.assert_array_equal(r.t, times)
    assert list(r.mode) == [1, 1, 1, 4, 5, 5, 5]
    np.testing.assert_allclose(r.end_effector[-1], paper_compiled.end_effector[-1], rtol=1e-12)
    # switches sit on the disk edges: the dense output at the switch instants
    phi = paper_compiled.at(paper_compiled.switch_times)
    x = armnav.core.kinematics.end_effector(np.array([5.0, 5.0]), np.full(6, 4.2), phi)
    for p, xp in enumerate(x):
        assert math.dist(xp, armnav.paper_example().landmarks[p].center) == pytest.approx(0.5, abs=1e-9)


def _pieces(model, p, phi):
    n = model.n
    px, py, tj, dtj = np.empty(n + 1), np.empty(n + 1), np.zeros(n), np.zeros(n)
    parts = [np.empty(n) for _ in range(5)]
    hx = np.empty(3)
    prm = mode_params(model, p)
    tp, toff = model.term_params
    gp = np.zeros((2, n + 1))
    big_r, _, _ = C.state(0.0, phi, prm, model.fixed, model.jt, tp, toff, px, py, tj, dtj, gp)
    C.jac_from_state(phi, big_r, prm, px, py, model.fixed, model.jt, toff, dtj, gp, *parts, hx)
    jx, jy, rj, w, cdt = parts
    return prm, jx, jy, rj, tj.copy(), w, cdt, hx


@pytest.mark.parametrize("n", [2, 7, 30])
def test_kernel_rhs_and_hessian_match_lyapunov_module(n):
    rng = np.random.default_rng(n)
    model = Model.from_scenario(_scenario(rng, n))
    p = 1
    phi = model.phi0
    prm, jx, jy, rj, tj, w, cdt, hx = _pieces(model, p, phi)
    out = np.empty(n)
    ws = [np.empty(n + 1), np.empty(n + 1), np.zeros(n), np.zeros(0), np.zeros((2, n + 1))]
    smin, _ = C.rhs(0.0, phi, prm, model.fixed, model.jt, *model.term_params, model.gain, np.zeros(0), *ws, out)
    np.testing.assert_allclose(out, -model.gain * lyapunov_gradient(model, p, phi), rtol=1e-12, atol=1e-14)
    hess = np.empty((n, n))
    C.hessian(model.jt, jx, jy, rj, tj, w, cdt, hx, hess)
    np.testing.assert_allclose(hess, lyapunov_hessian(model, p, phi), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("n", [3, 25, 200])
def test_structured_solve_matches_dense(n):
    """(I/(h gamma) + diag(g) H) x = b by the O(n) tridiagonal + Woodbury route."""
    rng = np.random.default_rng(7 * n)
    model = Model.from_scenario(_scenario(rng, n))
    phi = model.phi0
    _, jx, jy, rj, tj, w, cdt, hx = _pieces(model, 1, phi)
    hess = np.empty((n, n))
    C.hessian(model.jt, jx, jy, rj, tj, w, cdt, hx, hess)
    b = rng.normal(size=n)
    for h in (1e-4, 1e-1, 10.0):
        m = np.eye(n) / (h * K.RODAS4.gamma) + model.gain[:, None] * hess
        ref = np.linalg.solve(m, b)
        ws = dict(mat=np.empty((1, 1)), piv=np.empty(1, np.int64), dl=np.empty(n - 1), d=np.empty(n),
                  du=np.empty(n - 1), du2=np.empty(max(n - 2, 1)), ipiv=np.empty(n, np.int64),
                  u=np.empty((4, n)), z=np.empty((4, n)), cap=np.empty((4, 4)), cpiv=np.empty(4, np.int64))
        K.prepare(True, h * K.RODAS4.gamma, model.gain, jx, jy, rj, tj, w, cdt, hx, ws["mat"], ws["mat"], ws["piv"], ws["dl"],
                  ws["d"], ws["du"], ws["du2"], ws["ipiv"], ws["u"], ws["z"], ws["cap"], ws["cpiv"])
        out = np.empty(n)
        K.solve(True, model.gain, jx, jy, rj, tj, ws["mat"], ws["piv"], ws["dl"], ws["d"], ws["du"], ws["du2"],
                ws["ipiv"], ws["z"], ws["cap"], ws["cpiv"], b, out, np.empty(n), np.empty(4))
        np.testing.assert_allclose(out, ref, rtol=1e-8, atol=1e-10 * np.max(np.abs(ref)))


def test_tridiagonal_solver_pivots():
    rng = np.random.default_rng(3)
    n = 9
    dl, d, du = rng.normal(size=n - 1), rng.normal(size=n) * 1e-3, rng.normal(size=n - 1)
    a = np.diag(d) + np.diag(dl, -1) + np.diag(du, 1)
    b = rng.normal(size=n)
    ref = np.linalg.solve(a, b)
    du2, ipiv = np.empty(n - 2), np.empty(n, np.int64)
    K.tri_factor(dl, d, du, du2, ipiv)
    K.tri_solve(dl, d, du, du2, ipiv, b)
    np.testing.assert_allclose(b, ref, rtol=1e-9)


def test_a_1000_link_arm_simulates():
    r = armnav.simulate(long_arm(1000), t_final=2.0)
    assert r.method == "compiled"
    assert r.angles.shape[1] == 1000
    assert r.proof_ok and r.domain_kept
    assert r.nfev < 3000


def test_long_arm_structured_path_agrees_with_scipy():
    sc = long_arm(24, t_final=5.0)
    _agree(armnav.simulate(sc, method="compiled", rtol=1e-10, atol=1e-12),
           armnav.simulate(sc, method="scipy", rtol=1e-10, atol=1e-12))


def test_unsupported_fields_fall_back_to_scipy():
    import dataclasses

    @dataclasses.dataclass(frozen=True)
    class ControlPlus(Control):
        jerk_limit: float | None = None   # a field the kernel does not know

    sc = armnav.paper_example(t_final=0.2)
    sc2 = sc.replace(control=ControlPlus(xi=0.001, gain=0.05, tau=1e-5, jerk_limit=1.0))
    assert "jerk_limit" in supports(sc2)
    assert armnav.simulate(sc2).method == "scipy"
    with pytest.raises(armnav.ScenarioError, match="compiled"):
        armnav.simulate(sc2, method="compiled")
    sc3 = sc.replace(control=ControlPlus(xi=0.001, gain=0.05, tau=1e-5))   # unset: still compiled
    assert armnav.simulate(sc3).method == "compiled"


def test_compile_notice_knows_whether_numba_must_compile(tmp_path, monkeypatch):
    """armnav.support.compile_note asks numba's own cache index: a fresh cache folder means a compile
    (one line, before the work), the real one after a run does not."""
    import io
    from armnav.support import compile_note
    from armnav.integrators import _rodas_kernel
    armnav.simulate(armnav.paper_example(t_final=1.0))   # compiles or loads the real kernel
    assert compile_note.cached(_rodas_kernel.run_mode)
    assert not compile_note.pending(["integrators._rodas_kernel:run_mode"])
    index = _rodas_kernel.run_mode._cache._cache_file
    monkeypatch.setattr(index, "_index_path", str(tmp_path / "missing.nbi"))   # as an empty cache sees it
    assert not compile_note.cached(_rodas_kernel.run_mode)
    out = io.StringIO()
    assert compile_note.notice("run", stream=out)
    line = out.getvalue()
    assert line.count("\n") == 1 and "compiling" in line and " s on 2 cores" in line
    assert compile_note.notice("something new", functions=[_rodas_kernel.run_mode], seconds=200, stream=out)
    assert "about 3 min on 2 cores" in out.getvalue()
    monkeypatch.setenv("NUMBA_DISABLE_JIT", "1")
    assert not compile_note.notice("run", stream=out)
