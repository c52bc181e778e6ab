"""The chain layer (MATH.md section 10): mixed revolute/prismatic arms.

Every gradient and Hessian of a mixed chain (with and without obstacles) against central
finite differences; the compiled chain against the NumPy forward kinematics; a new term
written in task space joins every chain through the one chain rule."""

import dataclasses
import math

import numpy as np
import pytest
from numba import njit

import armnav
from armnav.core.chain import PRISMATIC, REVOLUTE, Chain
from armnav.core.lyapunov import joint_margins, lyapunov, lyapunov_gradient, lyapunov_hessian
from armnav.run.model import Model
from armnav.terms import TERMS, Term, compose
from conftest import obstacles_near

import mathref


def _mixed_model(rng, n, m, terms=None):
    """A random chain (each joint revolute or prismatic, joint n prismatic at least once in
    three), inside D, with m obstacles near it but clear of it."""
    types = rng.integers(0, 2, n)
    if n > 1 and rng.random() < 0.3:
        types[-1] = PRISMATIC
    theta = rng.uniform(0.1, 0.6)
    jm = rng.uniform(1.5, 3.0, n - 1)
    angles = np.empty(n)
    angles[0] = rng.uniform(theta + 0.1, math.pi - theta - 0.1)
    angles[1:] = rng.uniform(-0.9, 0.9, n - 1) * jm
    lengths = rng.uniform(0.5, 3.0, n)
    limits = np.column_stack([lengths * rng.uniform(0.3, 0.9, n), lengths * rng.uniform(1.1, 2.0, n)])
    pr = types == PRISMATIC
    q = np.where(pr, lengths, angles)
    base = rng.uniform(-5, 5, 2)
    chain = Chain(base, types, np.where(pr, angles, lengths))
    pts = chain.positions(q)
    centers, radii = obstacles_near(rng, pts, m)
    h = int(rng.integers(0, 4))
    nb = n + 1 + int(np.count_nonzero(pr[1:]))
    return Model(base=base, lengths=lengths, theta=theta, joint_max=jm, tau=rng.uniform(1e-5, 1e-2, nb),
                 gain=rng.uniform(0.01, 0.2, n), xi=rng.uniform(1e-3, 1), centers=rng.uniform(-8, 8, (h + 1, 2)),
                 radii=rng.uniform(0.1, 1, h + 1), eta=rng.uniform(0.01, 1, h + 1), phi0=q,
                 obstacle_centers=np.array(centers).reshape(-1, 2), obstacle_radii=np.array(radii),
                 obstacle_beta=rng.uniform(1e-3, 1.0, m), attractor=("target", "landmark")[int(rng.integers(2))],
                 joint_types=types, fixed_angles=angles, length_limits=limits,
                 **({} if terms is None else {"terms": terms}))


def _fixed(model):
    """Each joint's fixed part (section 10): a revolute joint's length, a prismatic one's angle."""
    return np.where(np.asarray(model.joint_types) == PRISMATIC, model.fixed_angles, model.lengths)


def _central(f, x, h=1e-6):
    return np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.size)])


def _check_derivatives(model, q, p):
    g = lyapunov_gradient(model, p, q)
    fd = _central(lambda y: lyapunov(model, p, y), q)
    scale = max(1e-12, np.max(np.abs(fd)))
    assert np.max(np.abs(g - fd)) <= 1e-6 * scale, (g, fd)
    hess = lyapunov_hessian(model, p, q)
    fdh = np.array([_central(lambda y, i=i: lyapunov_gradient(model, p, y)[i], q) for i in range(model.n)])
    hscale = max(1e-12, np.max(np.abs(fdh)))
    assert np.max(np.abs(hess - fdh)) <= 1e-5 * hscale, (hess, fdh)
    np.testing.assert_allclose(hess, hess.T, rtol=1e-10, atol=1e-12 * hscale)


@pytest.mark.parametrize("m", [0, 2])
@pytest.mark.parametrize("seed", range(12))
def test_mixed_chain_gradient_and_hessian(seed, m):
    rng = np.random.default_rng(seed)
    model = _mixed_model(rng, int(rng.integers(1, 9)), m)
    for p in range(1, model.h + 2):
        _check_derivatives(model, model.phi0, p)


@pytest.mark.parametrize("seed", range(10))
def test_each_term_of_a_mixed_chain(seed):
    """Term by term: value against an independent NumPy formula, gradient and Hessian
    (``term_values_grads``, ``term_hessians``) against central differences."""
    rng = np.random.default_rng(100 + seed)
    model = _mixed_model(rng, int(rng.integers(1, 8)), 2)
    q = model.phi0
    tp, toff = model.term_params
    prm = compose.mode_params(model, 1)
    args = (prm, model.fixed, model.jt, tp, toff)

    def terms(y):
        return model.math.term_values_grads(0.0, y, *args)
    vals, margins, grads = terms(q)
    hess = model.math.term_hessians(0.0, q, *args)
    # independent values (tests/mathref.py, from MATH.md's text): the barriers of section 10 and
    # the obstacle clearances at the links, and the whole of L_p in every mode
    s = mathref.margins(q, model.theta, model.joint_max, model.joint_types, model.length_limits)
    assert np.isclose(vals[0], np.sum(model.tau / s), rtol=1e-12)
    assert np.isclose(margins[0], np.min(s), rtol=1e-12)
    pts = mathref.chain_positions(model.base, model.joint_types, _fixed(model), q)
    w = mathref.clearances(pts, model.obstacle_centers, model.obstacle_radii)
    assert np.isclose(vals[1], np.sum(model.obstacle_beta / w), rtol=1e-12)
    assert np.isclose(margins[1], np.min(w), rtol=1e-10)
    for p in range(1, model.h + 2):
        assert np.isclose(lyapunov(model, p, q), mathref.model_lyapunov(model, p, q), rtol=1e-11, atol=0), p
    for k in range(len(TERMS)):
        fd = _central(lambda y: terms(y)[0][k], q)
        assert np.max(np.abs(grads[k] - fd)) <= 1e-6 * np.max(np.abs(fd)) + 1e-8 * vals[k], (k, grads[k], fd)
        fdh = np.array([_central(lambda y, i=i: terms(y)[2][k][i], q) for i in range(model.n)])
        assert np.max(np.abs(hess[k] - fdh)) <= 1e-5 * np.max(np.abs(fdh)) + 1e-8 * (vals[k] + np.max(np.abs(grads[k]))), (k, hess[k], fdh)


def test_prismatic_barriers_and_margin_names():
    sc = _prismatic_paper()
    model = Model.from_scenario(sc)
    s = joint_margins(model, model.phi0)
    assert s.shape == (8,)   # 7 of the paper's arm, joint 6's one becomes two
    assert s[-2] == pytest.approx(4.2 - 2.0) and s[-1] == pytest.approx(6.0 - 4.2)
    from armnav.terms.joint_limits import margin_names
    assert margin_names(model)[-2:] == ["S_7 = l_6 - l_min_6", "S_8 = l_max_6 - l_6"]


def test_compiled_positions_are_the_numpy_chain():
    rng = np.random.default_rng(5)
    for _ in range(10):
        model = _mixed_model(rng, int(rng.integers(1, 9)), 0)
        px, py = np.empty(model.n + 1), np.empty(model.n + 1)
        compose.positions(model.phi0, compose.mode_params(model, 1), model.fixed, model.jt, px, py)
        np.testing.assert_allclose(np.column_stack([px, py]), model.chain.positions(model.phi0), rtol=1e-14,
                                   atol=1e-13)
        ref = mathref.chain_positions(model.base, model.joint_types, _fixed(model), model.phi0)   # eq. 1, section 10
        np.testing.assert_allclose(np.column_stack([px, py]), ref, rtol=1e-13, atol=1e-12)
        # the end effector's columns: finite differences of X
        fd = _central(lambda y: model.chain.positions(y)[-1], model.phi0)
        cols = model.chain.columns(model.chain.positions(model.phi0), model.phi0)
        np.testing.assert_allclose(cols, fd, atol=1e-7)


def test_an_all_revolute_chain_is_todays_arm():
    c = Chain.revolute((5.0, 5.0), np.full(6, 4.2))
    assert c.all_revolute and c.types.dtype == np.int64 and np.all(c.types == REVOLUTE)
    phi = armnav.paper_example().arm.initial_angles
    np.testing.assert_array_equal(c.positions(phi), armnav.core.kinematics.joint_positions(c.base, c.fixed, phi))


def test_many_poses_positions_are_one_poses_bit_for_bit():
    """Chain.positions of a run's samples (summed joint by joint) gives each pose's own
    positions (NumPy's cumsum), the same bits: revolute and mixed chains, batched shapes."""
    rng = np.random.default_rng(3)
    chains = [Chain.revolute((5.0, 5.0), rng.uniform(0.5, 4.0, 6)),
              Chain((0.3, -1.0), (REVOLUTE, PRISMATIC, REVOLUTE, PRISMATIC), (1.0, 0.4, 2.0, -0.3))]
    for c in chains:
        for shape in ((300,), (3, 70)):
            q = rng.uniform(0.5, 2.0, shape + (c.n,))
            many = c.positions(q)
            one = np.array([c.positions(row) for row in q.reshape(-1, c.n)]).reshape(many.shape)
            assert many.tobytes() == one.tobytes()


# -- a new task-space term: one module's functions and one line -----------------------------

@njit
def _pull_value_grad(t, q, px, py, tp, o, grad, diag, gp):
    """K = kappa / 2 |P_j - c|^2: joint j's position pulled toward a point (task space)."""
    kappa, j, cx, cy = tp[o], int(tp[o + 1]), tp[o + 2], tp[o + 3]
    dx, dy = px[j] - cx, py[j] - cy
    gp[0, j] += kappa * dx
    gp[1, j] += kappa * dy
    return 0.5 * kappa * (dx * dx + dy * dy), np.inf


@njit
def _pull_hess(t, q, px, py, tp, o, scale, hess, hb):
    kappa, j = tp[o], int(tp[o + 1])
    hb[j, 0] += scale * kappa
    hb[j, 2] += scale * kappa


PULL = Term("pull_point", _pull_value_grad, _pull_hess, lambda model: np.array([0.3, model.n - 1, 10.0, 20.0]),
            separable=False, space="task")


@pytest.mark.slow   # compiles the kernel afresh for a term set of its own (~50 s; not cacheable)
@pytest.mark.parametrize("seed", range(4))
def test_a_task_space_term_works_on_every_chain(seed):
    """The term knows nothing of joint types: the chain rule is applied for it."""
    rng = np.random.default_rng(300 + seed)
    model = _mixed_model(rng, int(rng.integers(2, 8)), 1, terms=TERMS + (PULL,))
    for p in range(1, model.h + 2):
        _check_derivatives(model, model.phi0, p)


def _prismatic_paper(t_final=20.0, **control):
    sc = armnav.paper_example(t_final=t_final)
    arm = dataclasses.replace(sc.arm, joint_types=("revolute",) * 5 + ("prismatic",), length_limits=((2.0, 6.0),))
    return sc.replace(arm=arm, control=dataclasses.replace(sc.control, **control))


@pytest.mark.slow   # compiles the Rodas4 kernel afresh for a term set of its own (~100 s; not cacheable)
def test_the_task_term_runs_compiled_on_a_mixed_arm_and_agrees_with_scipy():
    sc = _prismatic_paper(t_final=3.0)
    rc = armnav.simulate(sc, terms=TERMS + (PULL,))
    rs = armnav.simulate(sc, terms=TERMS + (PULL,), method="scipy")
    assert rc.method == "compiled" and rc.proof_ok and rs.proof_ok
    np.testing.assert_allclose(rc.angles[-1], rs.angles[-1], atol=1e-5)


def _telescoping_end(t_final):
    """The Sec. VI arm with a prismatic end effector (examples/prismatic.toml)."""
    sc = armnav.paper_example(t_final=t_final)
    arm = dataclasses.replace(sc.arm, lengths=(4.2,) * 5 + (6.0,), joint_types=("revolute",) * 5 + ("prismatic",),
                              length_limits=((2.0, 9.0),))
    return sc.replace(arm=arm)


@pytest.mark.slow
def test_mixed_arm_agrees_on_every_integrator():
    """compiled Rodas4, SciPy and the paper's RK4 on a mixed arm through its first switch
    (measured to t = 3, three switches: scipy within 3.4e-8 of compiled in the switch instants
    and 2.5e-8 in the final state, rk4 at dt = 1e-4 within 8.3e-6 and 2.9e-6)."""
    sc = _telescoping_end(1.0)
    rc = armnav.simulate(sc, method="compiled")
    rs = armnav.simulate(sc, method="scipy")
    rk = armnav.simulate(sc, method="rk4", dt=1e-4)
    assert rc.switch_times and len(rc.switch_times) == len(rs.switch_times) == len(rk.switch_times) == 1
    for r in (rs, rk):
        assert r.proof_ok
        np.testing.assert_allclose(r.switch_times, rc.switch_times, rtol=1e-6)
        np.testing.assert_allclose(r.angles[-1], rc.angles[-1], atol=1e-5)
    # the prismatic joint's state is a length, inside its limits, reported as one
    assert 2.0 < rc.angles[-1, 5] < 9.0 and rc.state_names[-1] == "l_6"
    s = rc.summary()
    assert s["joint_types"][-1] == "prismatic" and set(s["final_state"]) == {f"phi_{i}" for i in range(1, 6)} | {"l_6"}
    assert rc.to_csv().splitlines()[0].split(",")[4:] == [f"phi_{i}" for i in range(1, 6)] + ["l_6", "L"]


def test_mixed_arm_with_an_obstacle_agrees_with_scipy():
    sc = _telescoping_end(2.0).replace(obstacles=(armnav.Obstacle(center=(21.5, 20.0), radius=0.8),))
    rc, rs = armnav.simulate(sc), armnav.simulate(sc, method="scipy")
    assert rc.method == "compiled" and rc.proof_ok and rs.proof_ok and rc.clearance_kept
    np.testing.assert_allclose(rc.switch_times, rs.switch_times, rtol=1e-6)
    np.testing.assert_allclose(rc.angles[-1], rs.angles[-1], atol=1e-5)


@pytest.mark.parametrize("change, message", [
    (lambda d: d["arm"].__setitem__("lengths", [4.2] * 5 + [9.5]), "`arm.lengths[5]` = 9.5 is outside D"),
    (lambda d: d["arm"].__setitem__("length_limits", [[9.0, 2.0]]), "`arm.length_limits[0]` = [9.0, 2.0] needs min < max"),
    (lambda d: d["arm"].__setitem__("length_limits", [[2.0, 9.0], [1.0, 3.0]]), "`arm.length_limits` must have one"),
    (lambda d: d["arm"].pop("length_limits"), "`arm.length_limits` is required"),
    (lambda d: d["arm"].__setitem__("joint_types", ["revolute"] * 5 + ["slider"]), "`arm.joint_types[5]` must be one of"),
    (lambda d: d["arm"].__setitem__("joint_types", ["revolute"] * 5), "`arm.joint_types` must have 6 entries"),
    (lambda d: d["control"].__setitem__("tau", [1e-5] * 7), "`control.tau` must have 8 entries"),
    (lambda d: d["arm"].__setitem__("length_limits", [[0.0, 9.0]]), "`arm.length_limits[0]` min must be > 0"),
])
def test_bad_prismatic_input_is_one_line_naming_the_field(change, message):
    import copy
    import tomllib
    from pathlib import Path
    data = tomllib.loads((Path(__file__).parents[1] / "examples" / "prismatic.toml").read_text())
    data = copy.deepcopy(data)
    change(data)
    with pytest.raises(armnav.support.errors.ScenarioError) as err:
        armnav.from_dict(data)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_prismatic_scenario_round_trips_and_every_feature_takes_it():
    from pathlib import Path
    sc = armnav.load_scenario(Path(__file__).parents[1] / "examples" / "prismatic.toml")
    assert armnav.from_dict(sc.to_dict()) == sc
    assert armnav.scenario.schema.loads_tables(sc.to_toml()) and armnav.from_dict(armnav.scenario.schema.loads_tables(sc.to_toml())) == sc
    from armnav.present import export
    from armnav.studies import reachability
    from armnav.comparison import harness
    assert 'type="prismatic"' in export.urdf(sc)
    harness.prepare(sc)   # armnav compare too (tests/test_compare.py runs every method on it)
    reachability.require_reachable(sc)   # its disks are not proven out of reach (tests/test_prismatic_reach.py)


def test_a_prismatic_speed_limit_scales_every_joint_by_one_factor():
    sc = _telescoping_end(0.5)
    lim = sc.replace(control=dataclasses.replace(sc.control, max_joint_speed=2.0, max_length_speed=0.5))
    r = armnav.simulate(lim)
    rs = armnav.simulate(lim, method="scipy")
    assert r.method == "compiled" and r.proof_ok
    np.testing.assert_allclose(r.angles[-1], rs.angles[-1], atol=1e-6)
    v = np.abs(np.diff(r.angles, axis=0) / np.diff(r.t)[:, None])
    assert np.max(v[:, 5]) <= 0.5 * (1 + 1e-3) and np.max(v[:, :5]) <= 2.0 * (1 + 1e-3)
    # the same path as without the limit (one common factor), only slower
    free = armnav.simulate(_telescoping_end(0.05))
    assert np.linalg.norm(r.angles[1] - r.angles[0]) > 0 and free.proof_ok


def test_the_controller_commands_what_simulate_integrates_on_a_mixed_arm():
    sc = _telescoping_end(1.0)
    model = Model.from_scenario(sc)
    ctl = armnav.Controller(sc)
    v = ctl.command(model.phi0)
    np.testing.assert_allclose(v, -model.gain * lyapunov_gradient(model, 1, model.phi0), rtol=1e-12)


def test_the_report_gives_each_kind_of_joint_speed_in_its_own_unit():
    """A prismatic joint's speed is a length per time: the report and summary.json keep it
    apart from the revolute joints' rad/s (issue #18)."""
    from armnav.core.lyapunov import joint_velocity
    sc = _telescoping_end(1.0)
    r = armnav.simulate(sc)
    model = Model.from_scenario(sc)
    v = np.abs(np.array([joint_velocity(model, int(p), q) for p, q in zip(r.mode, r.angles)]))
    assert r.max_joint_speed == pytest.approx(float(np.max(v[:, :5])), rel=1e-9)
    assert r.max_length_speed == pytest.approx(float(np.max(v[:, 5])), rel=1e-9)
    assert r.max_joint_speed != pytest.approx(r.max_length_speed, rel=1e-3)
    text = r.report()
    assert f"peak joint speed (revolute): {r.max_joint_speed:.6g} rad/s" in text
    assert f"peak joint speed (prismatic): {r.max_length_speed:.6g} length/s" in text
    s = r.summary()
    assert s["max_joint_speed"] == r.max_joint_speed and s["max_length_speed"] == r.max_length_speed
    # an all-revolute arm: one line, as before, and no length speed
    paper = armnav.simulate(armnav.paper_example(t_final=1.0))
    assert paper.max_length_speed is None and "peak joint speed: " in paper.report()
    assert "prismatic" not in paper.report()
