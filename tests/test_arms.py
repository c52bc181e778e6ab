"""Several arms (MATH.md section 11): the composite's math, its runs and its bad inputs.

The math is checked against central differences at states where the arms are close (the
coupling terms large), on a mixed revolute/prismatic arm and on three arms; the runs against
SciPy, against a one-arm run of the same arm, and against link-to-link distances computed here
from ``.joint_positions()``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import armnav
from armnav.run.arms_model import ArmsModel
from armnav.scenario.arms import parse_arms, two_arm_example
from armnav.support.errors import ScenarioError
from armnav.terms import composite as A
from armnav.terms.obstacles import slot

ARM = {"lengths": [1.0, 1.0, 1.0], "link1_limit": 0.2, "joint_max": 2.8, "link_radius": 0.1, "gain": 1.0}


def _data(*arms, **control):
    return {"arms": [{**ARM, **a} for a in arms], "control": {"xi": 0.01, "tau": 1e-4, "arm_beta": 0.01, **control},
            "simulation": {"t_final": 60.0}}


def close_pair():
    """Two arms whose links pass within ~0.1 of each other's joints (large coupling terms)."""
    return parse_arms(_data(
        {"base": [0.0, 0.0], "initial_angles": [0.9, 0.3, 0.2], "target": {"center": [2.0, 1.5], "radius": 0.2, "eta": 0.1}},
        {"base": [2.6, 0.0], "initial_angles": [2.3, -0.4, 0.9], "target": {"center": [0.9, 1.2], "radius": 0.2, "eta": 0.1},
         "joint_types": ["revolute", "prismatic", "revolute"], "lengths": [1.0, 1.1, 1.0], "length_limits": [[0.5, 1.6]]},
        attractor="landmark"))


def three_arms():
    return parse_arms(_data(
        {"base": [0.0, 0.0], "initial_angles": [0.5, 0.6, 0.6],
         "landmarks": [{"center": [2.0, 2.2], "radius": 0.3, "eta": 0.1}],
         "target": {"center": [2.5, 1.4], "radius": 0.25, "eta": 0.1}},
        {"base": [3.5, 0.0], "initial_angles": [2.2, 1.2, 1.2], "target": {"center": [0.9, 0.5], "radius": 0.25, "eta": 0.1}},
        {"base": [1.75, 4.2], "initial_angles": [1.0, 1.0, 1.0], "link1_limit": 0.2,
         "target": {"center": [0.6, 2.6], "radius": 0.25, "eta": 0.1}}))


def lone_arm_moving_obstacle():
    """One arm in [[arms]] with a moving obstacle only (no fixed-obstacle term to hold)."""
    d = _data({"base": [0.0, 0.0], "initial_angles": [0.9, 0.3, 0.2],
               "target": {"center": [2.0, 1.5], "radius": 0.2, "eta": 0.1}})
    d["obstacles"] = [{"center": [1.2, 1.6], "radius": 0.2, "velocity": [0.1, 0.0]}]
    return parse_arms(d)


def _fd(model, modes, q, t=0.0, eps=1e-6):
    prm, fixed, jt, tp, toff = model.args(modes)
    e = np.eye(q.size)
    value = lambda x: A.value_at(t, x, prm, fixed, jt, tp, toff)[0]   # noqa: E731
    grad = lambda x: A.gradient_at(t, x, prm, fixed, jt, tp, toff)    # noqa: E731
    g_fd = np.array([(value(q + eps * d) - value(q - eps * d)) / (2 * eps) for d in e])
    h_fd = np.array([(grad(q + eps * d) - grad(q - eps * d)) / (2 * eps) for d in e])
    return grad(q), A.hessian_at(t, q, prm, fixed, jt, tp, toff), g_fd, h_fd


def close_pair_ranged():
    """close_pair with a range (MATH.md section 11) its pairs straddle: some within, some beyond."""
    return dataclasses.replace(close_pair(), arm_range=0.3)


def three_arms_ranged():
    return dataclasses.replace(three_arms(), arm_range=0.5)


@pytest.mark.parametrize("make", [close_pair, three_arms, two_arm_example, lone_arm_moving_obstacle,
                                  close_pair_ranged, three_arms_ranged])
def test_gradient_and_hessian_match_central_differences(make):
    sc = make()
    model = ArmsModel.from_scenario(sc)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(6):
        q = model.phi0 + 0.03 * rng.standard_normal(model.n)
        modes = tuple(int(rng.integers(1, m.h + 2)) for m in model.models)
        prm, fixed, jt, tp, toff = model.args(modes)
        if not A.value_at(0.0, q, prm, fixed, jt, tp, toff)[1] > 1e-3:
            continue
        g, h, g_fd, h_fd = _fd(model, modes, q)
        assert np.max(np.abs(g - g_fd)) <= 1e-6 * np.max(np.abs(g)) + 1e-9
        assert np.max(np.abs(h - h_fd)) <= 1e-5 * np.max(np.abs(h)) + 1e-8
        assert np.allclose(h, h.T, rtol=1e-12, atol=1e-12 * np.max(np.abs(h)))
        checked += 1
    assert checked >= 4


def test_the_coupling_is_what_the_check_sees():
    """The cross terms matter at a close state: without them the gradient is off."""
    sc = close_pair()
    model = ArmsModel.from_scenario(sc)
    prm, fixed, jt, tp, toff = model.args((1, 1))
    q = model.phi0
    g = A.gradient_at(0.0, q, prm, fixed, jt, tp, toff)
    own = np.concatenate([m.math.gradient_at(0.0, qa, *_one(m, 1, model, a, q))
                          for a, (m, qa) in enumerate(zip(model.models, model.split(q)))])
    assert np.max(np.abs(g - own)) > 1e-3 * np.max(np.abs(g))


def _one(m, p, model, a, q):
    """Arm a's own arguments with the other arms' points as its disks, where they are at q."""
    from armnav.terms.compose import mode_params
    tp, toff = m.term_params
    tp = tp.copy()
    pts = [pp for b, pp in enumerate(model.positions(q)) if b != a]
    o = toff[A.OBSTACLES]
    for j, (x, y) in enumerate(np.concatenate(pts)):
        tp[slot(o, model.static[a] + j)] = x
        tp[slot(o, model.static[a] + j) + 1] = y
    return mode_params(m, p), m.fixed, m.jt, tp, toff


def test_every_arm_moves_down_the_gradient_of_the_whole():
    """q' = -g dL/dq of the composite: dL/dt = -sum g |dL/dq|^2 (section 11's proof)."""
    sc = close_pair()
    model = ArmsModel.from_scenario(sc)
    prm, fixed, jt, tp, toff = model.args((1, 1))
    q = model.phi0
    v, margin, speed, total = A.velocity_at(0.0, q, prm, fixed, jt, tp, toff, model.gain, np.zeros(0))
    g = A.gradient_at(0.0, q, prm, fixed, jt, tp, toff)
    assert np.allclose(v, -model.gain * g, rtol=1e-12)
    dt = 1e-7
    rate = (A.value_at(0.0, q + dt * v, prm, fixed, jt, tp, toff)[0]
            - A.value_at(0.0, q - dt * v, prm, fixed, jt, tp, toff)[0]) / (2 * dt)
    assert rate == pytest.approx(-np.sum(model.gain * g * g), rel=1e-5)


def _segment_distance(a, b, c, d):
    """Distance between segments [a, b] and [c, d] (k, 2) each, computed independently."""
    def point_seg(p, s0, s1):
        u = s1 - s0
        s = np.clip(np.sum((p - s0) * u, axis=-1) / np.sum(u * u, axis=-1), 0, 1)
        return np.linalg.norm(s0 + s[..., None] * u - p, axis=-1)
    return np.min([point_seg(a, c, d), point_seg(b, c, d), point_seg(c, a, b), point_seg(d, a, b)], axis=0)


def _min_link_distance(res):
    pos = res.joint_positions()
    worst = np.inf
    for a in range(len(pos)):
        for b in range(a + 1, len(pos)):
            for i in range(pos[a].shape[1] - 1):
                for j in range(pos[b].shape[1] - 1):
                    d = _segment_distance(pos[a][:, i], pos[a][:, i + 1], pos[b][:, j], pos[b][:, j + 1])
                    need = res.scenario.link_radii[a] + res.scenario.link_radii[b]
                    worst = min(worst, float(np.min(d)) - need)
    return worst


@pytest.mark.parametrize("make", [two_arm_example, three_arms])
def test_arms_that_must_pass_each_other_reach_with_the_links_apart(make):
    res = armnav.simulate(make())
    assert res.status == "reached", res.message
    assert all(r.status == "reached" for r in res.arms)
    assert res.lyapunov_nonincreasing and res.domain_kept and res.proof_ok
    gap = _min_link_distance(res)
    assert gap > 0
    assert res.min_arm_clearance == pytest.approx(gap, abs=1e-9) or res.min_arm_clearance <= gap + 1e-9
    assert res.min_arm_clearance > 0
    for r in res.arms:
        assert r.joint_positions().shape == (len(res.t), r.scenario.arm.n + 1, 2)
        assert r.end_effector.shape == (len(res.t), 2)


def test_compiled_and_scipy_agree():
    a = armnav.simulate(two_arm_example(), method="compiled")
    b = armnav.simulate(two_arm_example(), method="scipy")
    assert a.status == b.status == "reached"
    for ra, rb in zip(a.arms, b.arms):
        assert len(ra.switch_times) == len(rb.switch_times)
        assert np.allclose(ra.switch_times, rb.switch_times, atol=1e-4)
    t = np.linspace(0, 60, 61)
    assert np.max(np.abs(a.at(t) - b.at(t))) < 1e-4


def test_one_arm_in_arms_tables_runs_as_the_one_arm_file():
    sc = armnav.paper_example(t_final=20.0)
    d = sc.to_dict()
    arm = dict(d["arm"])
    arm.update(gain=d["control"].pop("gain"), landmarks=d["landmarks"], target=d["target"])
    multi = armnav.from_dict({"arms": [arm], "control": d["control"], "simulation": d["simulation"]})
    a = armnav.simulate(sc)
    b = armnav.simulate(multi)
    assert b.status == a.status
    assert np.allclose(b.arms[0].switch_times, a.switch_times, rtol=0, atol=1e-9)
    t = np.linspace(0, 20, 41)
    assert np.max(np.abs(b.at(t) - a.at(t))) < 1e-7


@pytest.mark.parametrize("method", ["compiled", "scipy", "rk4"])
def test_one_arm_in_arms_tables_is_bit_identical_to_the_one_arm_file(method):
    """K = 1 has no arm-to-arm term: it runs on the one-chain model and kernel, so its record is
    the [arm] file's, bit for bit, in every integrator (the composite's path gave 3e-15 and
    took ~3x as long)."""
    sc = armnav.paper_example(t_final=1.0)
    d = sc.to_dict()
    arm = dict(d["arm"])
    arm.update(gain=d["control"].pop("gain"), landmarks=d["landmarks"], target=d["target"])
    multi = armnav.from_dict({"arms": [arm], "control": d["control"], "simulation": d["simulation"]})
    kw = {"dt": 2e-4} if method == "rk4" else {}
    a = armnav.simulate(sc, method=method, **kw)
    b = armnav.simulate(multi, method=method, **kw)
    r = b.arms[0]
    assert b.n_arms == 1 and b.status == a.status and b.method == a.method
    assert np.array_equal(b.t, a.t) and np.array_equal(r.angles, a.angles)
    assert np.array_equal(r.end_effector, a.end_effector) and np.array_equal(b.lyapunov, a.lyapunov)
    assert r.switch_times == a.switch_times and (b.nfev, b.njev) == (a.nfev, a.njev)
    assert b.min_arm_clearance == np.inf and b.proof_ok == (a.lyapunov_nonincreasing and a.domain_kept)


@pytest.mark.parametrize("ob", [armnav.Obstacle(center=(16.0, 9.0), radius=0.8, velocity=(-1.0, 0.0)),
                                armnav.Obstacle(center=None, radius=0.8, path=((0.0, 16.0, 9.0), (3.0, 10.0, 9.0)))])
def test_one_arm_in_arms_tables_with_a_moving_obstacle_runs_as_the_one_arm_file(ob):
    """Only moving obstacles and no other arm: the composite's obstacle term is then empty (no
    fixed obstacle, no disks), and the moving ones must still count, in L and in its Hessian
    (they once did not: L without them, and a Hessian off by 0.4% that took Rodas4 250x the
    evaluations)."""
    sc = armnav.paper_example(t_final=20.0).replace(obstacles=(ob,))
    d = sc.to_dict()
    arm = dict(d["arm"])
    arm.update(gain=d["control"].pop("gain"), landmarks=d["landmarks"], target=d["target"])
    multi = armnav.from_dict({"arms": [arm], "control": d["control"], "simulation": d["simulation"],
                              "obstacles": d["obstacles"]})
    model, one = ArmsModel.from_scenario(multi), armnav.Model.from_scenario(sc)
    for t in (0.0, 0.5, 1.0):
        assert armnav.core.lyapunov.domain_margin(one, 1, one.phi0, t) > 0
        prm, fixed, jt, tp, toff = model.args((1,))
        assert A.value_at(t, model.phi0, prm, fixed, jt, tp, toff)[0] == pytest.approx(
            armnav.core.lyapunov.lyapunov(one, 1, one.phi0, t), rel=1e-12)
        from armnav.run.arms_closed_loop import ArmsDynamics
        from armnav.core.closed_loop import ModeDynamics
        from armnav.core.switching import RULES
        rules = [RULES["reach"](one, one.chain.positions(one.phi0)[-1])]
        composite = ArmsDynamics(model, (2,), rules, 1e-6).jac(t, one.phi0 + 0.01)
        np.testing.assert_allclose(composite, ModeDynamics(one, 2).jac(t, one.phi0 + 0.01), rtol=1e-12, atol=1e-12)
    a = armnav.simulate(sc)
    b = armnav.simulate(multi)
    assert b.status == a.status and b.nfev <= 1.1 * a.nfev
    np.testing.assert_allclose(b.arms[0].switch_times, a.switch_times, rtol=0, atol=1e-9)
    t = np.linspace(0, 20, 41)
    assert np.max(np.abs(b.at(t) - a.at(t))) < 1e-8


def test_speed_limit_holds_for_every_arm():
    sc = two_arm_example()
    from dataclasses import replace
    sc = sc.replace(control=replace(sc.control, max_joint_speed=0.1))
    res = armnav.simulate(sc)
    assert res.status == "reached", res.message
    assert max(r.max_joint_speed for r in res.arms) <= 0.1 * (1 + 1e-9)


def test_t_eval_samples_every_arm():
    res = armnav.simulate(two_arm_example(), t_eval=[0.0, 1.0, 30.0])
    assert list(res.t) == [0.0, 1.0, 30.0]
    assert all(r.angles.shape == (3, 3) for r in res.arms)


def test_summary_and_csv_carry_every_arm(tmp_path):
    res = armnav.simulate(two_arm_example())
    res.write_summary(tmp_path / "summary.json")
    res.write_csv(tmp_path / "trajectory.csv")
    import json
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["n_arms"] == 2 and [a["status"] for a in s["arms"]] == ["reached", "reached"]
    assert s["arm_clearance_at"]["arm"] in (1, 2)
    head = (tmp_path / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert head[:2] == ["t", "L"] and "arm2_phi_3" in head and "arm1_L" in head


def _err(data):
    with pytest.raises(ScenarioError) as e:
        armnav.from_dict(data)
    msg = str(e.value)
    assert "\n" not in msg
    return msg


def test_bad_inputs_name_the_field():
    base = two_arm_example().to_dict()
    d = dict(base, arm=base["arms"][0])
    assert "`arm`" in _err(d)
    d = _data({"base": [0.0, 0.0], "initial_angles": [0.9, 0.3, 0.2], "target": {"center": [2.0, 1.5], "radius": 0.2, "eta": 0.1}},
              {"base": [0.05, 0.0], "initial_angles": [0.9, 0.3, 0.2], "target": {"center": [2.0, 1.5], "radius": 0.2, "eta": 0.1}})
    assert "overlap at the start" in _err(d)
    d = two_arm_example().to_dict()
    d["obstacles"] = [{"center": [3.2, 0.4], "radius": 0.1}]
    assert "arms[1]" in _err(d)
    d = two_arm_example().to_dict()
    d["arms"][1]["initial_angles"] = [2.2, 1.2, 3.0]
    assert "`arms[1].initial_angles[2]`" in _err(d)
    d = two_arm_example().to_dict()
    d["arms"][0]["link_radius"] = -1
    assert "`arms[0].link_radius`" in _err(d)
    d = two_arm_example().to_dict()
    d["control"]["arm_beta"] = 0
    assert "`control.arm_beta`" in _err(d)
    d = two_arm_example().to_dict()
    del d["arms"][1]["target"]
    assert "arms[1].target" in _err(d)
    d = two_arm_example().to_dict()
    d["arms"][0]["colour"] = "red"
    assert "`arms[0].colour`" in _err(d)
    d = two_arm_example().to_dict()
    d["arms"] = []
    assert "`arms`" in _err(d)


def test_rk4_agrees_with_the_compiled_path():
    """The paper's fixed-step RK4 runs the composite (ArmsDynamics' fun and events, its
    per-stage check of every arm's margins and of the arm-to-arm clearances): on its grid, the
    switch times and the path within its error at dt = 0.01 (measured: 2e-7 and 1e-7 at
    t_final = 60); a dt too large is one line naming the arm and the margin, before D is left."""
    sc = two_arm_example(t_final=20.0)
    a = armnav.simulate(sc, method="compiled")
    b = armnav.simulate(sc, method="rk4", dt=0.01)
    assert a.status == b.status == "reached" and b.proof_ok and b.domain_kept
    assert b.method == "rk4"
    for ra, rb in zip(a.arms, b.arms):
        assert len(ra.switch_times) == len(rb.switch_times)
        np.testing.assert_allclose(rb.switch_times, ra.switch_times, rtol=0, atol=1e-5)
    steps = np.diff(b.t[(b.t > 1.0)])                         # past the switch: the grid of dt
    np.testing.assert_allclose(steps, 0.01, rtol=0, atol=1e-9)
    t = np.linspace(0, 20, 41)
    assert np.max(np.abs(a.at(t) - b.at(t))) < 1e-5
    assert b.min_arm_clearance == pytest.approx(a.min_arm_clearance, abs=1e-5)
    with pytest.raises(armnav.DomainError, match=r"^rk4 with dt = 0\.5 would leave the domain D at t = 0\.5: arm 1's "
                                                 r"joint 1 breaks S_1 = phi_1 - theta > 0") as err:
        armnav.simulate(sc, method="rk4", dt=0.5)
    assert err.value.joint == 1 and err.value.constraint == "S_1 = phi_1 - theta"
    with pytest.raises(ScenarioError, match="`dt` is required"):
        armnav.simulate(sc, method="rk4")
    # at dt = 0.25 it stays in D but L rises: the proof check says so, as rk4's error, not a bug
    # (at dt = 0.2 L rose only once the arms rested, where eq. 8 made L ~ 0: the floor holds it)
    c = armnav.simulate(two_arm_example(), method="rk4", dt=0.25)
    assert not c.lyapunov_nonincreasing and not c.proof_ok
    assert "rk4's fixed step does not control its error" in c.message and "BUG" not in c.message


def test_rk4_stage_check_names_the_arm_pair():
    """Two arms whose links would cross: the composite's check names the link and the point."""
    from armnav.run.arms_closed_loop import ArmsDynamics
    from armnav.core.switching import RULES
    model = ArmsModel.from_scenario(two_arm_example())
    rules = [RULES["reach"](m, m.chain.positions(m.phi0)[-1]) for m in model.models]
    dyn = ArmsDynamics(model, (1, 1), rules, 1e-6)
    assert dyn.outside(model.phi0) is None
    y = model.phi0.copy()
    p2 = model.positions(y)[0][2]         # arm 1's P_2; arm 2 stretched straight at it from its base
    y[3:6] = [np.arctan2(p2[1], p2[0] - 3.5), 0.0, 0.0]
    assert 2.0 < np.hypot(p2[1], p2[0] - 3.5) < 3.0   # on arm 2's link 3
    bad = dyn.outside(y)
    assert bad is not None and bad.contact is None
    assert bad.what == "bring arm 2's link 3 onto joint 3 of arm 1" and bad.joint == 3
    assert bad.constraint == "arm 2's link 3 clear of joint 3 of arm 1"
    # a step of arm 2 from above arm 1's outer joints to below them, both ends clear: jumped
    y0, y1 = y.copy(), y.copy()
    y0[3], y1[3] = 2.178, 2.85
    assert dyn.outside(y0) is None and dyn.outside(y1) is None
    jump = dyn.jumped(y0, 0.0, y1, 0.01)
    assert jump is not None and jump.what.startswith("jump arm ") and " across " in jump.what and jump.contact is None
    assert dyn.jumped(y0, 0.0, y0, 0.01) is None


def test_a_file_round_trips():
    sc = three_arms()
    back = armnav.from_dict(sc.to_dict())
    assert back.to_dict() == sc.to_dict()
    import tomllib
    assert armnav.from_dict(tomllib.loads(sc.to_toml())).to_dict() == sc.to_dict()


def test_a_moving_obstacle_among_several_arms():
    """An obstacle crossing between two arms: avoided by both (clearance measured here against
    where it is at each sample), the proof checked without dL/dt|_q; compiled = SciPy."""
    d = two_arm_example().to_dict()
    d["obstacles"] = [{"center": [1.75, 3.3], "radius": 0.15, "velocity": [0.0, -0.05]}]
    sc = armnav.from_dict(d)
    a = armnav.simulate(sc)
    b = armnav.simulate(sc, method="scipy")
    assert a.status == b.status
    assert a.lyapunov_nonincreasing and b.lyapunov_nonincreasing
    for res in (a, b):
        for r in res.arms:
            pos = r.joint_positions()
            o = np.array([1.75, 3.3]) + np.outer(res.t, [0.0, -0.05])
            for i in range(pos.shape[1] - 1):
                u = pos[:, i + 1] - pos[:, i]
                s = np.clip(np.sum((o - pos[:, i]) * u, axis=1) / np.sum(u * u, axis=1), 0, 1)
                dist = np.linalg.norm(pos[:, i] + s[:, None] * u - o, axis=1)
                if res.status != "failed":
                    assert np.min(dist) > 0.15
    if a.status == "failed":   # it parks on arm 1's link at the target: caught, and said so
        assert "arm 1" in a.message and "obstacles[0]" in a.message and "link" in a.message
        assert a.t[-1] == pytest.approx(b.t[-1], abs=1e-4)
    t = np.linspace(0, min(float(a.t[-1]), float(b.t[-1])), 31)
    assert np.max(np.abs(a.at(t) - b.at(t))) < 1e-3


def test_simulate_many_runs_several_arms_and_checks_them_first():
    from armnav.studies.batch import simulate_many
    sc = two_arm_example(t_final=5.0)
    runs = simulate_many([sc, sc], workers=2)
    alone = armnav.simulate(sc)
    assert [len(r.arms) for r in runs] == [2, 2]
    assert all(np.allclose(r.at([5.0]), alone.at([5.0]), atol=1e-12) for r in runs)
    with pytest.raises(ScenarioError, match=r"scenarios\[1\].*several arms need the term `obstacles`"):
        simulate_many([armnav.paper_example(t_final=1.0), sc], workers=1, terms=armnav.terms.TERMS[:1])


def _independent_l(sc, y, modes):
    """The composite L of MATH.md section 11, from the text alone (NumPy, no armnav math): each
    arm's eq. (8) with its joint-limit barriers and, in its bracket, beta_arm / W for every link
    against every point of the other arms, W = (d^2 - (r_a + r_b)^2) / 2, and those barriers
    once more outside the factor, times eps_a = 0.01 r_target^2 / 2 (eq. 8', section 8)."""
    def points(arm, q):
        head, p, out = 0.0, np.asarray(arm.base, float), [np.asarray(arm.base, float)]
        for i, kind in enumerate(arm.types):
            head += q[i] if kind == "revolute" else arm.initial_angles[i]
            p = p + (arm.lengths[i] if kind == "revolute" else q[i]) * np.array([np.cos(head), np.sin(head)])
            out.append(p)
        return np.array(out)

    def d2(a, b, o):
        u = b - a
        s = np.clip(np.dot(o - a, u) / np.dot(u, u), 0.0, 1.0)
        return float(np.sum((a + s * u - o) ** 2))

    sizes = [one.arm.n for one in sc.arms]
    qs = np.split(y, np.cumsum(sizes)[:-1])
    pts = [points(one.arm, q) for one, q in zip(sc.arms, qs)]
    total = 0.0
    for a, (one, q) in enumerate(zip(sc.arms, qs)):
        arm, x = one.arm, pts[a][-1]
        goals = [(lm.center, lm.eta) for lm in one.landmarks] + [(one.target.center, one.target.eta)]
        c, eta = goals[modes[a] - 1]
        big_c = 0.5 * np.sum((x - np.asarray(one.target.center)) ** 2)
        big_a = 0.5 * np.sum((x - np.asarray(c)) ** 2)
        s, lim = [], iter(arm.length_limits or [])
        for i, kind in enumerate(arm.types):
            if kind == "prismatic":
                lo, hi = next(lim)
                s += [q[i] - lo, hi - q[i]]
            elif i == 0:
                s += [q[0] - arm.link1_limit, np.pi - arm.link1_limit - abs(q[0])]
            else:
                s.append(arm.joint_max - abs(q[i]))
        bracket = sc.control.xi + eta * big_a + float(np.sum(np.asarray(sc.control.tau, float) / np.array(s)))
        pairs = 0.0
        for b in range(len(sc.arms)):
            if b != a:
                rr = sc.link_radii[a] + sc.link_radii[b]
                # section 11's range: psi(W) = (1 - W/W_c)^3 / W below W_c = ((R + rho)^2 - R^2)/2, else 0
                w_c = 0.5 * ((rr + sc.arm_range) ** 2 - rr * rr)
                psi = lambda w: (1.0 - w / w_c) ** 3 / w if w < w_c else 0.0   # noqa: E731 (1/W with no range)
                pairs += sum(sc.arm_beta * psi(0.5 * (d2(pts[a][i], pts[a][i + 1], o) - rr * rr))
                             for o in pts[b] for i in range(arm.n))
        total += big_c * (bracket + pairs) + 0.01 * 0.5 * one.target.radius ** 2 * pairs
    return total


@pytest.mark.parametrize("make", [close_pair, three_arms, close_pair_ranged, three_arms_ranged])
def test_the_composite_is_section_11_as_written(make):
    """L, and q' = -g dL/dq, against an implementation of MATH.md section 11 from its text."""
    sc = make()
    model = ArmsModel.from_scenario(sc)
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(8):
        q = model.phi0 + 0.03 * rng.standard_normal(model.n)
        modes = tuple(int(rng.integers(1, m.h + 2)) for m in model.models)
        prm, fixed, jt, tp, toff = model.args(modes)
        value, margin = A.value_at(0.0, q, prm, fixed, jt, tp, toff)
        if not margin > 1e-3:
            continue
        assert value == pytest.approx(_independent_l(sc, q, modes), rel=1e-12)
        by_arm = A.arm_values_many(np.zeros(1), q[None, :], prm, fixed, jt, tp, toff)[0]   # the reports' L_a
        assert by_arm.sum() == pytest.approx(value, rel=1e-12)
        eps = 1e-6
        g_fd = np.array([(_independent_l(sc, q + eps * e, modes) - _independent_l(sc, q - eps * e, modes)) / (2 * eps)
                         for e in np.eye(q.size)])
        v = A.velocity_at(0.0, q, prm, fixed, jt, tp, toff, model.gain, np.zeros(0))[0]
        assert np.max(np.abs(v + model.gain * g_fd)) <= 1e-6 * np.max(np.abs(v))
        checked += 1
    assert checked >= 4


# -- squeezes (issue 27) ----------------------------------------------------------------------

def parked_and_pushed(prismatic=False):
    """Arm 1 rests at its target from t = 0 (F_1 ~ 0); arm 2's target is on arm 1's link 2, so
    arm 2 pushes it. With eq. (8)'s F_1-weighted pair barrier arm 1 did not yield: clearance
    2e-15, and the compiled path said "loosen rtol/atol", SciPy "a bug", rk4 "L rose"."""
    a1 = {"base": [0.0, 0.0], "initial_angles": [0.9, 0.3, 0.2],
          "target": {"center": [1.1540, 2.7007], "radius": 0.2, "eta": 0.1}}
    if prismatic:
        a1.update(joint_types=["revolute", "prismatic", "revolute"], length_limits=[[0.5, 1.6]])
    a2 = {"base": [2.6, 0.0], "initial_angles": [1.4, 0.3, 0.3],
          "target": {"center": [0.803, 1.249], "radius": 0.2, "eta": 0.1}}
    return parse_arms(_data(a1, a2))


@pytest.mark.slow
@pytest.mark.parametrize("prismatic", [False, True])
def test_an_arm_parked_at_its_target_yields_to_another_in_every_integrator(prismatic):
    sc = parked_and_pushed(prismatic)
    outcomes = []
    for method, kw in (("compiled", {}), ("scipy", {}), ("rk4", {"dt": 0.01})):
        r = armnav.simulate(sc, method=method, **kw)
        outcomes.append(r.status)
        assert r.min_arm_clearance > 0.01, (method, r.min_arm_clearance, r.message)
        assert all(a.min_margin > 0.1 for a in r.arms), (method, r.message)
        assert "bug" not in r.message and "loosen" not in r.message and "rose" not in r.message, (method, r.message)
    assert outcomes == ["reached"] * 3


def test_a_squeeze_is_named_whichever_integrator_saw_it():
    """The end state of a squeeze (a joint pressed within 1e-6 of its limit, or two arms'
    links within 1e-6 (r_a + r_b)): one sentence naming the arm, the joint, the other arm and
    the clearance, for the steps vanishing (compiled) and the domain event (SciPy) alike."""
    from armnav.run.arms_result import _failure_culprit
    sc = parked_and_pushed()
    model = ArmsModel.from_scenario(sc)
    y = model.phi0.copy()
    y[1] = 2.8 - 1e-9   # arm 1's joint 2 at its limit (joint_max 2.8)
    said = [_failure_culprit(sc, model, [(1, 1)], 13.9, y, 0, kind, "the step size vanished")
            for kind in ("integrator", "domain")]
    assert said[0] == said[1]
    a, msg = said[0]
    assert a == 0 and msg.startswith("arm 1 was squeezed at t = 13.9: arm 2 pressed its joint 2 against its limit")
    assert "link" in msg and "bug" not in msg and "loosen" not in msg


def _check(sc):
    from importlib import import_module
    import_module("armnav.run.driver").check(sc)   # what a run checks before any work


def test_an_arm_beta_that_overflows_is_refused_naming_it():
    """Issue 27: arm_beta = 1e300 ran and failed at t = 0 blaming "lengths, gain, xi, tau or eta"."""
    sc = two_arm_example()
    _check(sc.replace(arm_beta=1e10))      # large, but float64 holds it
    with pytest.raises(ScenarioError, match=r"^`control.arm_beta` = 1e\+300 overflows float64 at the start"):
        _check(sc.replace(arm_beta=1e300))


def test_physics_and_tune_tables_are_checked_as_in_a_one_arm_file():
    """Issue 27: an [[arms]] file with [tune] trials = -3 or [physics] density = -5 ran."""
    from armnav.scenario.loading import from_dict
    for table, key, value in (("tune", "trials", -3), ("physics", "density", -5)):
        d = two_arm_example().to_dict()
        d[table] = {key: value}
        with pytest.raises(ScenarioError, match=rf"`{table}.{key}`"):
            from_dict(d)
        one = armnav.paper_example().to_dict()
        one[table] = {key: value}
        with pytest.raises(ScenarioError, match=rf"`{table}.{key}`"):
            from_dict(one)


def test_max_length_speed_without_a_prismatic_joint_is_refused():
    """Issue 27: it was silently ignored. Refused (not warned): a limit that limits nothing is a
    mistake of the file, as `--rate` without `--trajectory` is; with several arms the shared
    key holds for the arms with prismatic joints, and is refused only when none has one."""
    from armnav.scenario.loading import from_dict
    one = armnav.paper_example().to_dict()
    one["control"]["max_length_speed"] = 2.0
    with pytest.raises(ScenarioError, match=r"^`control.max_length_speed` = 2.0 limits prismatic joints, and "
                                            r"this 6-link arm has none"):
        from_dict(one)
    d = two_arm_example().to_dict()
    d["control"]["max_length_speed"] = 2.0
    with pytest.raises(ScenarioError, match=r"none of the 2 arms has one"):
        from_dict(d)
    d["arms"][1]["joint_types"] = ["revolute", "prismatic", "revolute"]
    d["arms"][1]["length_limits"] = [[0.5, 2.0]]
    sc = from_dict(d)
    assert [a.control.max_length_speed for a in sc.arms] == [None, 2.0]
    assert sc.control.max_length_speed == 2.0 and from_dict(sc.to_dict()).arms == sc.arms   # round trip
    # the shared control replaced (as `armnav run --switching` does) keeps it where it applies
    from dataclasses import replace
    again = sc.replace(control=replace(sc.control, switching="reach"))
    assert [a.control.max_length_speed for a in again.arms] == [None, 2.0]


def test_every_scenario_and_result_answers_the_k_arms_interface():
    """One arm is the K = 1 case: a one-arm scenario and result are their own and only arm, so
    code written over ``.arms`` serves every K (issue 25); ``in_arms_tables`` says only how the
    file is written."""
    sc = armnav.paper_example(t_final=0.2)
    res = armnav.simulate(sc)
    assert (sc.n_arms, sc.arms, sc.in_arms_tables) == (1, (sc,), False)
    assert (res.n_arms, res.arms[0] is res, res.in_arms_tables) == (1, True, False)
    assert res.landmarks_visited == min(len(res.switch_times), len(sc.landmarks))
    two = two_arm_example(t_final=0.2)
    r2 = armnav.simulate(two)
    assert (two.n_arms, two.in_arms_tables, r2.n_arms, r2.in_arms_tables) == (2, True, 2, True)
    assert all(a.n_arms == 1 and a.arms == (a,) for a in two.arms)


def test_no_module_asks_whether_a_scenario_has_several_arms_by_its_type():
    """The arm count is asked through the interface (``n_arms``, ``arms``, ``in_arms_tables``),
    never by a type name, ``hasattr`` or ``getattr`` on those names."""
    import re
    from pathlib import Path
    src = Path(armnav.__file__).parent
    pattern = re.compile(r"__name__ == .Arms|hasattr\([^)]*[\"'](n_arms|arms)[\"']|getattr\([^)]*[\"'](n_arms|arms)[\"']")
    found = [f"{p.relative_to(src)}:{i}" for p in src.rglob("*.py")
             for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not found, found


def test_one_arm_and_the_composite_give_the_integrators_one_contract():
    """Every integrator takes an ``integrators.base.Problem``: one arm's ModeDynamics and the
    composite's ArmsDynamics both are one (the compiled integrator asks each for its kernel
    inputs, never which kind it is)."""
    from armnav.core.closed_loop import ModeDynamics
    from armnav.integrators import Problem
    from armnav.run.arms_closed_loop import ArmsDynamics
    one = armnav.Model.from_scenario(armnav.paper_example())
    assert isinstance(ModeDynamics(one, 1), Problem)
    kern, where, fixed, structured, n, timing = ModeDynamics(one, 1).kernel_inputs(
        [armnav.integrators.Domain()])
    assert n == one.n and kern is one.kernel and list(where) == [-1, 0, -1]
    assert all(callable(getattr(ArmsDynamics, name)) for name in
               ("fun", "jac", "domain_margin", "outside", "jumped", "kernel_inputs"))

    class NoKernel:
        model = one

        def fun(self, t, y): ...
        def jac(self, t, y): ...
        def domain_margin(self, y, t=0.0): ...
        def outside(self, y, t=0.0): ...
        def jumped(self, y0, t0, y1, t1): ...
    assert not isinstance(NoKernel(), Problem)


# -- a range for the pairs (MATH.md section 11, issue 26) -----------------------------------

def test_a_range_is_read_written_and_checked():
    data = two_arm_example().to_dict()
    assert "arm_range" not in data["control"]   # none by default: section 11's 1/W
    data["control"]["arm_range"] = 0.5
    sc = parse_arms(data)
    assert sc.arm_range == 0.5 and parse_arms(sc.to_dict()).arm_range == 0.5
    for bad in (0, -1.0, "far", float("nan")):
        data["control"]["arm_range"] = bad
        with pytest.raises(ScenarioError, match=r"^`control.arm_range` must be > 0") as e:
            parse_arms(data)
        assert "\n" not in str(e.value)


def test_arms_beyond_the_range_pay_nothing_and_move_as_alone():
    """With a range, arms farther apart than it add exactly nothing (the boxes' culling skips
    them): the composite L is the sum of the arms' own, and each arm runs as its one-arm file."""
    from armnav.run.model import Model
    from armnav.terms.compose import mode_params
    far = dataclasses.replace(parse_arms(_data(
        {"base": [0.0, 0.0], "initial_angles": [0.9, 0.3, 0.2], "target": {"center": [2.0, 1.5], "radius": 0.2, "eta": 0.1}},
        {"base": [30.0, 0.0], "initial_angles": [0.9, 0.3, 0.2], "target": {"center": [32.0, 1.5], "radius": 0.2,
                                                                             "eta": 0.1}})), arm_range=1.0)
    model = ArmsModel.from_scenario(far)
    q = model.phi0

    def alone(one, qa):
        m = Model.from_scenario(one)
        tp, toff = m.term_params
        return m.math.value_at(0.0, qa, mode_params(m, 1), m.fixed, m.jt, tp.copy(), toff)[0]

    values = [alone(one, qa) for one, qa in zip(far.arms, model.split(q))]
    assert A.value_at(0.0, q, *model.args((1, 1)))[0] == pytest.approx(sum(values), rel=1e-13)
    # without the range the far arm is still felt (1/W never vanishes)
    plain = ArmsModel.from_scenario(dataclasses.replace(far, arm_range=float("inf")))
    assert A.value_at(0.0, q, *plain.args((1, 1)))[0] > sum(values) * (1 + 1e-9)
    both = armnav.simulate(far, t_final=5.0)
    for a, one in enumerate(far.arms):
        lone = armnav.simulate(one.replace(simulation=dataclasses.replace(one.simulation, t_final=5.0)))
        np.testing.assert_allclose(both.arms[a].at([5.0]), lone.at([5.0]), atol=1e-7)


def test_pairs_beyond_the_range_are_skipped_and_change_nothing():
    """Two arms 30 apart with a range: no pair is within it, so the composite flags no arm as
    near (its work region, prm[WORK]) and skips the pairs' pull-backs; its gradient and Hessian
    are then the arms' own to rounding (the cross blocks exactly 0). Arms 1 apart flag both."""
    from armnav.run.model import Model
    from armnav.terms.compose import mode_params
    arm = {"initial_angles": [0.9, 0.3, 0.2], "target": {"center": [2.0, 1.5], "radius": 0.2, "eta": 0.1}}

    def pair(dx):
        return dataclasses.replace(parse_arms(_data(
            dict(arm, base=[0.0, 0.0]),
            dict(arm, base=[dx, 0.0], target=dict(arm["target"], center=[2.0 + dx, 1.5])))), arm_range=0.5)
    far = pair(30.0)
    model = ArmsModel.from_scenario(far)
    q = model.phi0
    prm, fixed, jt, tp, toff = model.args((1, 1))
    w0 = int(prm[A.WORK])
    assert w0 == tp.size - A.work_size(2, 8, 4)
    g = A.gradient_at(0.0, q, prm, fixed, jt, tp, toff)
    assert list(tp[w0:w0 + 2]) == [0.0, 0.0]   # neither arm has a pair in range
    h = A.hessian_at(0.0, q, prm, fixed, jt, tp, toff)
    assert list(tp[w0:w0 + 2]) == [0.0, 0.0]
    assert np.all(h[:3, 3:] == 0.0) and np.all(h[3:, :3] == 0.0)
    for a, (one, qa) in enumerate(zip(far.arms, model.split(q))):
        m = Model.from_scenario(one)
        tpa, toffa = m.term_params
        args = (mode_params(m, 1), m.fixed, m.jt, tpa.copy(), toffa)
        np.testing.assert_allclose(g[3 * a:3 * a + 3], m.math.gradient_at(0.0, qa, *args), rtol=1e-13, atol=0)
        np.testing.assert_allclose(h[3 * a:3 * a + 3, 3 * a:3 * a + 3], m.math.hessian_at(0.0, qa, *args),
                                   rtol=1e-12, atol=1e-14)
    near = ArmsModel.from_scenario(pair(1.0))
    prm, fixed, jt, tp, toff = near.args((1, 1))
    A.gradient_at(0.0, near.phi0, prm, fixed, jt, tp, toff)
    assert list(tp[int(prm[A.WORK]):int(prm[A.WORK]) + 2]) == [1.0, 1.0]


def test_every_arm_certifies_its_clearance_to_the_disks():
    """eps_a beta psi(W) <= L_a <= L, and the composite L cannot rise within a mode combination:
    each arm's record carries the clearance its floor certifies (MATH.md sections 8, 11), below
    what it measured, per run of one of its modes; a moving disk's drift included."""
    d = two_arm_example().to_dict()
    d["obstacles"] = [{"center": [1.75, 3.4], "radius": 0.2}, {"center": [-1.6, 2.0], "radius": 0.2, "velocity": [0.02, 0.0]}]
    res = armnav.simulate(armnav.from_dict(d))
    assert res.proof_ok
    for r in res.arms:
        bounds = r.clearance_bounds
        assert bounds and {b["mode"] for b in bounds} == {int(p) for p in r.mode}
        assert all(0 < b["bound"] <= b["measured"] for b in bounds), bounds
        assert r.summary()["clearance_bounds"] == bounds
    assert armnav.simulate(two_arm_example()).arms[0].clearance_bounds is None   # nothing to keep clear of
