"""The joint-type seam is real (issue #18): two joint types written here, in the test file,
join the chain through ``armnav.joints.register`` alone, without a line of the package
changed, run on every integrator and pass the finite-difference checks of every gradient and
Hessian (with obstacles: the task-space chain rule too).

- ``bent``: a revolute joint whose link leaves at a fixed bend: link angle = q + BEND.
- ``screw``: a prismatic-like joint driven through a lead screw: link length = 1 + q / 2
  (a length rate of 1/2, not 1)."""

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

import armnav
from armnav import joints
from armnav.joints import prismatic, revolute
from armnav.core.lyapunov import lyapunov, lyapunov_gradient, lyapunov_hessian
from armnav.run.model import Model
from armnav.terms import compose

BEND = 0.3


def _bent_link(q, f):
    return q + BEND, f


def _screw_link(q, f):
    return f, 1.0 + 0.5 * q


BENT = SimpleNamespace(NAME="bent", SYMBOL="phi", KIND="angle", UNIT="rad", SPEED_UNIT="rad/s",
                       ANGLE_RATE=1.0, LENGTH_RATE=0.0, link=_bent_link, limits=revolute.limits, box=revolute.box)
SCREW = SimpleNamespace(NAME="screw", SYMBOL="s", KIND="length", UNIT="length", SPEED_UNIT="length/s",
                        ANGLE_RATE=0.0, LENGTH_RATE=0.5, link=_screw_link, limits=prismatic.limits, box=prismatic.box)


@pytest.fixture(scope="module")
def registered():
    joints.register(BENT)
    joints.register(SCREW)
    yield
    joints.unregister("screw")
    joints.unregister("bent")


def _scenario(t_final=2.0, obstacles=()):
    """The Sec. VI arm with joint 3 bent and link 6 on a screw (travel q in [2, 16]: 2 to 9 long)."""
    sc = armnav.paper_example(t_final=t_final)
    arm = dataclasses.replace(sc.arm, lengths=(4.2,) * 5 + (10.0,),
                              joint_types=("revolute", "revolute", "bent", "revolute", "revolute", "screw"),
                              initial_angles=sc.arm.initial_angles[:2] + (sc.arm.initial_angles[2] - BEND,)
                              + sc.arm.initial_angles[3:], length_limits=((2.0, 16.0),))
    return sc.replace(arm=arm, obstacles=tuple(obstacles))


def _central(f, x, h=1e-6):
    return np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.size)])


def test_a_type_must_turn_or_slide_and_names_are_unique():
    with pytest.raises(ValueError, match="exactly one of ANGLE_RATE, LENGTH_RATE"):
        joints.JointType.from_module(SimpleNamespace(**{**vars(BENT), "LENGTH_RATE": 1.0}), 9)
    with pytest.raises(ValueError, match="lacks link"):
        joints.JointType.from_module(SimpleNamespace(**{k: v for k, v in vars(BENT).items() if k != "link"}), 9)
    with pytest.raises(ValueError, match="registered already"):
        joints.register(revolute)
    with pytest.raises(armnav.support.errors.ScenarioError, match=r"`arm.joint_types\[2\]` must be one of 'revolute', "
                                                          r"'prismatic', got 'bent'"):
        _scenario()


def test_the_new_types_compile_into_the_chain_and_match_numpy(registered):
    sc = _scenario()
    model = Model.from_scenario(sc)
    assert model.joint_set == joints.registered() and model.math is not compose
    assert list(model.types) == [0, 0, 2, 0, 0, 3] and model.state_names[2:] == ["phi_3", "phi_4", "phi_5", "s_6"]
    n = model.n
    px, py = np.empty(n + 1), np.empty(n + 1)
    model.math.positions(model.phi0, model.math.mode_params(model, 1), model.fixed, model.jt, px, py)
    pts = model.chain.positions(model.phi0)
    np.testing.assert_allclose(np.column_stack([px, py]), pts, atol=1e-12)
    # the bend and the screw are there: the arm is the paper's start pose, link 6 is 1 + 10/2 = 6 long
    paper = armnav.paper_example().arm
    np.testing.assert_allclose(pts[:6], paper.chain.positions(np.array(paper.initial_angles))[:6], atol=1e-12)
    assert math.isclose(float(np.hypot(*(pts[6] - pts[5]))), 6.0, rel_tol=1e-12)
    # the NumPy columns are the central differences of the NumPy positions
    cols = model.chain.columns(pts, model.phi0)
    np.testing.assert_allclose(cols, _central(lambda y: model.chain.positions(y)[-1], model.phi0), atol=1e-7)


@pytest.mark.slow   # compiles the chain afresh for the registered types (not cacheable)
@pytest.mark.parametrize("with_obstacle", [False, True])
def test_every_gradient_and_hessian_of_the_new_types(registered, with_obstacle):
    obs = (armnav.Obstacle(center=(21.5, 20.0), radius=0.8),) if with_obstacle else ()
    model = Model.from_scenario(_scenario(obstacles=obs))
    rng = np.random.default_rng(3)
    for _ in range(4):
        q = model.phi0 + rng.uniform(-0.05, 0.05, model.n)
        for p in (1, model.h + 1):
            g = lyapunov_gradient(model, p, q)
            fd = _central(lambda y: lyapunov(model, p, y), q)
            assert np.max(np.abs(g - fd)) <= 1e-6 * np.max(np.abs(fd))
            hess = lyapunov_hessian(model, p, q)
            fdh = np.array([_central(lambda y, i=i: lyapunov_gradient(model, p, y)[i], q) for i in range(model.n)])
            assert np.max(np.abs(hess - fdh)) <= 1e-5 * np.max(np.abs(fdh))
    # the margins of the new joints come from their modules: S for the bend (phimax_3 - |phi_3|), two for the screw
    from armnav.terms.joint_limits import margin_names
    assert margin_names(model)[3] == "S_4 = phimax_3 - |phi_3|"
    assert margin_names(model)[-2:] == ["S_7 = l_6 - l_min_6", "S_8 = l_max_6 - l_6"]


@pytest.mark.slow
def test_the_new_types_run_on_every_integrator(registered):
    sc = _scenario(t_final=2.0, obstacles=(armnav.Obstacle(center=(21.5, 20.0), radius=0.8),))
    rc = armnav.simulate(sc, method="compiled")
    rs = armnav.simulate(sc, method="scipy")
    rk = armnav.simulate(sc, method="rk4", dt=1e-4)
    assert rc.method == "compiled"
    for r in (rc, rs, rk):
        assert r.proof_ok and r.clearance_kept
        assert 2.0 < r.angles[-1, 5] < 16.0
    for r in (rs, rk):
        assert len(r.switch_times) == len(rc.switch_times)
        np.testing.assert_allclose(r.switch_times, rc.switch_times, rtol=1e-5)
        np.testing.assert_allclose(r.angles[-1], rc.angles[-1], atol=1e-4)
    assert rc.state_names[-1] == "s_6" and rc.summary()["joint_types"][2] == "bent"
    # the package's own arms still take the package's (disk-cached) modules, unchanged
    paper = armnav.paper_example(t_final=1.0)
    assert Model.from_scenario(paper).math is compose


@pytest.mark.slow   # compiles the chain afresh for the registered types (not cacheable)
def test_features_written_per_built_in_type_refuse_a_new_one_in_one_line(registered):
    """The URDF/MJCF exports write frames per built-in type, and the reachability proof bounds
    revolute and prismatic links only: a new type is refused there (one line naming the field,
    the type and the joints), and its disks are never called unreachable."""
    from armnav.present import export
    from armnav.studies import reachability
    from armnav.physics import mjcf
    sc = _scenario()
    for call, feature in ((lambda: export.urdf(sc), "the URDF export"),
                          (lambda: mjcf.mjcf(sc), "the MJCF export")):
        with pytest.raises(armnav.support.errors.ScenarioError) as err:
            call()
        text = str(err.value)
        assert text.startswith("`arm.joint_types`: " + feature) and "bent or screw joints" in text
        assert "joints 3, 6" in text and "\n" not in text
    far = reachability.classify(sc, (500.0, 500.0), 0.5, "LM1")
    assert far.verdict == "unknown"


def _two_arms_bent(t_final=3.0):
    """The two-arm example with arm 1's last joint bent (its start pose unchanged in space)."""
    from armnav.scenario.arms import two_arm_example
    two = two_arm_example(t_final=t_final)
    first = two.arms[0]
    n = first.arm.n
    arm = dataclasses.replace(first.arm, joint_types=("revolute",) * (n - 1) + ("bent",),
                              initial_angles=first.arm.initial_angles[:-1] + (first.arm.initial_angles[-1] - BEND,))
    return two.replace_arm(0, first.replace(arm=arm)), two


def _fd_checks(model, modes, rng):
    """The composite's gradient and Hessian against central differences of its value."""
    prm, fixed, jt, tp, toff = model.args(modes)
    A = model.math
    for _ in range(3):
        q = model.phi0 + rng.uniform(-0.03, 0.03, model.n)
        value = lambda y: A.value_at(0.0, y, prm, fixed, jt, tp, toff)[0]   # noqa: E731
        grad = lambda y: A.gradient_at(0.0, y, prm, fixed, jt, tp, toff)   # noqa: E731
        g, fd = grad(q), _central(value, q)
        assert np.max(np.abs(g - fd)) <= 1e-6 * np.max(np.abs(fd))
        hess = A.hessian_at(0.0, q, prm, fixed, jt, tp, toff)
        fdh = np.array([_central(lambda y, i=i: grad(y)[i], q) for i in range(model.n)])
        assert np.max(np.abs(hess - fdh)) <= 1e-5 * np.max(np.abs(fdh))


@pytest.mark.slow   # compiles the composite afresh for the registered types (not cacheable)
def test_several_arms_run_a_new_type(registered):
    """Issue 25: the composite of several arms compiles its chain for the registered types too;
    its gradient and Hessian pass the finite-difference checks and the integrators agree."""
    from armnav.run.arms_model import ArmsModel
    from armnav.terms import composite
    bent, plain = _two_arms_bent()
    model = ArmsModel.from_scenario(bent)
    assert model.math is not composite and list(model.jt[:3]) == [0, 0, 2]
    # the bend is in the composite's chain: the same start points as the unbent arm's
    np.testing.assert_allclose(model.positions(model.phi0)[0], ArmsModel.from_scenario(plain).positions(
        ArmsModel.from_scenario(plain).phi0)[0], atol=1e-12)
    _fd_checks(model, (1, 1), np.random.default_rng(5))
    rc, rs = armnav.simulate(bent, method="compiled"), armnav.simulate(bent, method="scipy")
    assert rc.method == "compiled" and rc.proof_ok and rs.proof_ok
    np.testing.assert_allclose(rc.at([3.0]), rs.at([3.0]), atol=1e-5)
    # the bend moves arm 1 as the unbent arm with its last angle shifted by BEND (the same run, to the tolerances)
    rp = armnav.simulate(plain, method="compiled")
    np.testing.assert_allclose(rc.arms[0].joint_positions()[-1], rp.arms[0].joint_positions()[-1], atol=1e-4)
