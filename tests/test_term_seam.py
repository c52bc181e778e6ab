"""The term seam is real: a term written here, in the test file, joins L_p through
``armnav.terms`` and runs compiled (issue #9). The toy term pulls one joint toward an angle,
K = kappa / 2 (phi_j - phi*)^2: separable, so its Hessian is one diagonal entry."""

import dataclasses

import numpy as np
import pytest
from numba import njit

import armnav
from armnav.core.lyapunov import lyapunov, lyapunov_gradient, lyapunov_hessian
from armnav.run.model import Model
from armnav.terms import TERMS, Term

JOINT, ANGLE, KAPPA = 2, 0.3, 0.5


@njit
def _value_grad(t, phi, px, py, tp, o, grad, diag, gp):
    kappa, j, target = tp[o], int(tp[o + 1]), tp[o + 2]
    d = phi[j] - target
    grad[j] += kappa * d
    if diag.shape[0]:
        diag[j] += kappa          # separable: its whole Hessian
    return 0.5 * kappa * d * d, np.inf


@njit
def _hess_dense(t, phi, px, py, tp, o, scale, hess, hb):
    return


PULL = Term("pull", _value_grad, _hess_dense, lambda model: np.array([KAPPA, JOINT, ANGLE]),
            separable=True)
WITH_PULL = TERMS + (PULL,)


def _central(f, x, h=1e-6):
    return np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.size)])


@pytest.mark.slow
def test_the_toy_term_joins_the_lyapunov_function():
    sc = armnav.paper_example()
    plain, pulled = Model.from_scenario(sc), Model.from_scenario(sc, terms=WITH_PULL)
    phi = plain.phi0
    for p in range(1, plain.h + 2):
        c = 0.5 * float(np.sum((armnav.core.kinematics.end_effector(plain.base, plain.lengths, phi) - plain.target) ** 2))
        extra = c * 0.5 * KAPPA * (phi[JOINT] - ANGLE) ** 2     # inside the bracket, times C
        assert np.isclose(lyapunov(pulled, p, phi), lyapunov(plain, p, phi) + extra, rtol=1e-12)
        g = lyapunov_gradient(pulled, p, phi)
        np.testing.assert_allclose(g, _central(lambda y: lyapunov(pulled, p, y), phi), rtol=1e-6,
                                   atol=1e-6 * np.max(np.abs(g)))
        hess = lyapunov_hessian(pulled, p, phi)
        fd = np.array([_central(lambda y: lyapunov_gradient(pulled, p, y)[i], phi) for i in range(plain.n)])
        np.testing.assert_allclose(hess, fd, rtol=1e-5, atol=1e-5 * np.max(np.abs(hess)))


@pytest.mark.slow
def test_the_toy_term_runs_compiled_and_agrees_with_scipy():
    sc = armnav.paper_example(t_final=5.0)
    sc = sc.replace(control=dataclasses.replace(sc.control, gain=0.05))
    base = armnav.simulate(sc)
    rc = armnav.simulate(sc, terms=WITH_PULL)
    rs = armnav.simulate(sc, terms=WITH_PULL, method="scipy")
    assert rc.method == "compiled" and rs.method == "scipy"
    assert rc.proof_ok and rs.proof_ok
    np.testing.assert_allclose(rc.angles[-1], rs.angles[-1], atol=1e-5)
    # the pull is there: joint 3 ends nearer its angle than without the term
    assert abs(rc.angles[-1, JOINT] - ANGLE) < abs(base.angles[-1, JOINT] - ANGLE) - 0.05
    # and the package's own terms are untouched by it
    np.testing.assert_array_equal(armnav.simulate(sc).angles[-1], base.angles[-1])


def _two_arms(t_final=3.0):
    from armnav.scenario.arms import two_arm_example
    return two_arm_example(t_final=t_final)


@pytest.mark.slow   # compiles the composite afresh for the term set (not cacheable)
def test_the_toy_term_joins_every_arms_bracket_and_runs_on_several_arms():
    """Issue 25: a custom term runs on several arms: in every arm's bracket (L_a += F_a K(q_a)),
    compiled and SciPy agreeing, exact gradient and Hessian."""
    from armnav.run.arms_model import ArmsModel
    from armnav.terms import composite
    two = _two_arms()
    plain, pulled = ArmsModel.from_scenario(two), ArmsModel.from_scenario(two, terms=WITH_PULL)
    assert pulled.math is not composite and plain.math is composite
    q = plain.phi0
    lp = plain.math.value_at(0.0, q, *plain.args((1, 1)))[0]
    lq = pulled.math.value_at(0.0, q, *pulled.args((1, 1)))[0]
    extra = 0.0
    for m, qa in zip(plain.models, plain.split(q)):   # attractor "target": F_a = |X_a - target_a|^2 / 2
        f = 0.5 * float(np.sum((m.chain.positions(qa)[-1] - m.target) ** 2))
        extra += f * 0.5 * KAPPA * (qa[JOINT] - ANGLE) ** 2
    assert np.isclose(lq, lp + extra, rtol=1e-12)
    from test_joint_seam import _fd_checks
    _fd_checks(pulled, (1, 1), np.random.default_rng(2))
    rc = armnav.simulate(two, terms=WITH_PULL)
    rs = armnav.simulate(two, terms=WITH_PULL, method="scipy")
    base = armnav.simulate(two)
    assert rc.method == "compiled" and rc.proof_ok and rs.proof_ok
    np.testing.assert_allclose(rc.at([3.0]), rs.at([3.0]), atol=1e-5)
    assert not np.allclose(rc.at([3.0]), base.at([3.0]), atol=1e-3)   # the pull moves the arms
    with pytest.raises(armnav.ScenarioError, match="`terms`: several arms need the term `obstacles`"):
        armnav.simulate(two, terms=(TERMS[0], PULL))


def test_terms_that_differ_in_their_parameters_share_one_compile():
    """Term.with_params of other geometry or another range compiles the same code: one build
    (each had compiled its kernel afresh, ~80 s of CPU)."""
    from armnav.integrators.kernels import build, build_composite
    from armnav.terms import walls
    near = Term.with_params("walls", walls, walls.pack([[[1.0, 4.0], [3.0, 5.0]]], rho=1.0))
    far = Term.with_params("walls", walls, walls.pack([[[9.0, 4.0], [9.0, 8.0]]], rho=2.0))
    assert build(TERMS + (near,)) is build(TERMS + (far,))
    assert build_composite(TERMS + (near,)) is build_composite(TERMS + (far,))
    assert build(TERMS + (near,)) is not build(TERMS + (PULL,))
