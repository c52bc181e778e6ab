"""Each term of armnav.terms on its own: value against an independent NumPy formula (the
compiled and NumPy paths agree term by term), exact gradient and Hessian against central
finite differences (hypothesis), and the kernel's per-step L_p against the NumPy functions."""

import numpy as np
from hypothesis import given, settings, strategies as st

import armnav
from armnav.core.lyapunov import lyapunov, lyapunov_many
from armnav.run.model import Model
from armnav.terms import TERMS, compose
from test_obstacles import _random_model

import mathref

NAMES = [t.name for t in TERMS]


def _reference(model, phi):
    """The joint-limit and obstacle terms' values written from MATH.md (tests/mathref.py:
    kinematics, margins and clearances of its own, no armnav math)."""
    s = mathref.margins(phi, model.theta, model.joint_max)
    values = {"joint_limits": float(np.sum(model.tau / s))}
    pts = mathref.positions(model.base, model.lengths, phi)
    w = mathref.clearances(pts, model.obstacle_centers, model.obstacle_radii)     # (n, m)
    values["obstacles"] = float(np.sum(model.obstacle_beta / w)) if model.m else 0.0
    values["moving_obstacles"] = 0.0   # these obstacles are fixed (moving ones: test_moving_obstacles.py)
    return values, float(np.min(s)), (float(np.min(w)) if model.m else np.inf), model.n


def _terms(model, phi):
    tp, toff = model.term_params
    prm = compose.mode_params(model, 1)
    vals, margins, grads = model.math.term_values_grads(0.0, phi, prm, model.fixed, model.jt, tp, toff)
    hess = model.math.term_hessians(0.0, phi, prm, model.fixed, model.jt, tp, toff)
    return vals, margins, grads, hess


def _central(f, x, h=1e-6):
    return np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.size)])


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 9), st.integers(0, 3), st.integers(0, 2**32 - 1))
def test_each_term_value_gradient_hessian(n, m, seed):
    model = _random_model(np.random.default_rng(seed), n, m)
    phi = model.phi0
    vals, margins, grads, hess = _terms(model, phi)
    ref, smin, wmin, _ = _reference(model, phi)
    for k, name in enumerate(NAMES):
        assert np.isclose(vals[k], ref[name], rtol=1e-12, atol=1e-300), name
        value = lambda y, k=k: _terms(model, y)[0][k]  # noqa: E731
        g = grads[k]
        fd = _central(value, phi)
        scale = max(1e-12, np.max(np.abs(fd)))
        assert np.max(np.abs(g - fd)) <= 1e-6 * scale + 1e-9 * abs(vals[k]), (name, g, fd)
        fdh = np.array([_central(lambda y, i=i, k=k: _terms(model, y)[2][k][i], phi) for i in range(n)])
        hscale = max(1e-12, np.max(np.abs(fdh)))
        assert np.max(np.abs(hess[k] - fdh)) <= 1e-5 * hscale + 1e-8 * abs(vals[k]), (name, hess[k], fdh)
        np.testing.assert_allclose(hess[k], hess[k].T, rtol=1e-12, atol=1e-12 * hscale)
    assert np.isclose(margins[0], smin, rtol=1e-13) and (np.isclose(margins[1], wmin, rtol=1e-10) if m else margins[1] == np.inf)
    for p in range(1, model.h + 2):   # the whole of eq. 8 with them, every mode
        assert np.isclose(lyapunov(model, p, phi), mathref.model_lyapunov(model, p, phi), rtol=1e-11, atol=0), p
    # only the separable term (joint limits) has a diagonal Hessian
    assert np.count_nonzero(hess[0] - np.diag(np.diag(hess[0]))) == 0


def test_compiled_step_facts_are_the_numpy_lyapunov_values():
    """The kernel's L_p at each step (from its own RHS) equals lyapunov_many on the same samples,
    with and without obstacles and with the landmark attractor."""
    import dataclasses
    sc = armnav.paper_example(t_final=5.0)
    ob = sc.replace(obstacles=(armnav.scenario.schema.Obstacle(center=(21.5, 20.0), radius=0.8),
                               armnav.scenario.schema.Obstacle(center=(15.0, 26.5), radius=0.7)))
    lm = ob.replace(control=dataclasses.replace(ob.control, attractor="landmark"))
    for s in (sc, ob, lm):
        r = armnav.simulate(s)
        model = Model.from_scenario(s)
        np.testing.assert_allclose(r.lyapunov, lyapunov_many(model, r.mode, r.angles), rtol=1e-12)
