"""Obstacles (issue #4 part 2, MATH.md section 8): the avoidance terms beta_k / W_ik in L_p.

Checks: the exact point-segment distance, the exact gradient of L_p with obstacles against
central finite differences on random arms, the paper's example with an obstacle that the
unobstructed path runs through, an honest stall, and the input errors.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import armnav
from armnav.core.kinematics import joint_positions
from armnav.core.lyapunov import lyapunov, lyapunov_gradient, lyapunov_hessian
from armnav.run.model import Model
from armnav.core.clearance import clearance_functions, distances
from armnav.terms import compose
from armnav.scenario.loading import from_dict
from armnav.scenario.schema import DEFAULT_OBSTACLE_BETA, Obstacle
from armnav.scenario.examples import paper_example
from conftest import obstacles_near, run_cli

import mathref

# between LM2 (24, 17) and LM3 (19, 23): the unobstructed end effector passes through it
IN_THE_WAY = ((21.5, 20.0), 0.8)
# where links 5 and 6 sweep on the way to LM4: the arm gets trapped (a local minimum)
TRAP = ((14.0, 20.0), 1.0)


def _random_model(rng, n, m):
    """A random arm in D with m obstacles clear of it, and random landmarks."""
    theta = rng.uniform(0.1, 0.6)
    jm = rng.uniform(1.5, 3.0, n - 1)
    phi = np.empty(n)
    phi[0] = rng.uniform(theta + 0.1, math.pi - theta - 0.1)
    phi[1:] = rng.uniform(-0.9, 0.9, n - 1) * jm
    base, lengths = rng.uniform(-5, 5, 2), rng.uniform(0.5, 3.0, n)
    pts = joint_positions(base, lengths, phi)
    centers, radii = obstacles_near(rng, pts, m)
    h = int(rng.integers(0, 4))
    return Model(base=base, lengths=lengths, theta=theta, joint_max=jm, tau=rng.uniform(1e-5, 1e-2, n + 1),
                 gain=rng.uniform(0.01, 0.2, n), xi=rng.uniform(1e-3, 1), centers=rng.uniform(-8, 8, (h + 1, 2)),
                 radii=rng.uniform(0.1, 1, h + 1), eta=rng.uniform(0.01, 1, h + 1), phi0=phi,
                 obstacle_centers=np.array(centers).reshape(-1, 2), obstacle_radii=np.array(radii),
                 obstacle_beta=rng.uniform(1e-3, 1.0, m))


def _central(f, x, h=1e-6):
    out = np.empty(x.size)
    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = h
        out[j] = (f(x + e) - f(x - e)) / (2 * h)
    return out


def test_point_segment_distance_matches_brute_force():
    rng = np.random.default_rng(1)
    pts = rng.uniform(-5, 5, (5, 2))
    centers = rng.uniform(-8, 8, (40, 2))
    s = np.linspace(0, 1, 20001)
    dense = pts[:-1, None, :] + s[None, :, None] * (pts[1:] - pts[:-1])[:, None, :]      # (4, S, 2)
    brute = np.min(np.linalg.norm(dense[:, :, None, :] - centers[None, None], axis=-1), axis=1)
    assert np.allclose(distances(pts, centers), brute, atol=1e-3)
    # both kinds of closest point occur: an end of the segment and an interior point
    d = distances(pts, centers)
    ends = np.minimum(np.linalg.norm(pts[:-1, None] - centers, axis=-1), np.linalg.norm(pts[1:, None] - centers, axis=-1))
    assert np.any(np.isclose(d, ends)) and np.any(d < ends - 1e-3)


@pytest.mark.parametrize("seed", range(12))
def test_gradient_with_obstacles_is_exact(seed):
    rng = np.random.default_rng(100 + seed)
    n, m = int(rng.integers(1, 8)), int(rng.integers(1, 4))
    model = _random_model(rng, n, m)
    phi = model.phi0
    tp, toff = model.term_params
    prm = compose.mode_params(model, 1)

    def obstacle_term(y):  # (B, dB/dphi): the obstacle term alone (index 1 of TERMS)
        vals, _, grads = model.math.term_values_grads(0.0, y, prm, model.fixed, model.jt, tp, toff)
        return vals[1], grads[1]
    big_b, grad_b = obstacle_term(phi)
    fd_b = _central(lambda y: obstacle_term(y)[0], phi)
    assert np.allclose(grad_b, fd_b, rtol=1e-5, atol=1e-7 * max(1.0, abs(big_b)))
    # and the whole of L_p, every mode: its value against MATH.md's (tests/mathref.py), its
    # gradient against central differences
    for p in range(1, model.h + 2):
        assert np.isclose(lyapunov(model, p, phi), mathref.model_lyapunov(model, p, phi), rtol=1e-11, atol=0)
        g = lyapunov_gradient(model, p, phi)
        fd = _central(lambda y: lyapunov(model, p, y), phi)
        scale = np.max(np.abs(fd)) + 1e-12
        assert np.max(np.abs(g - fd)) <= 1e-6 * scale, (p, g, fd)


def test_link_clearance_depends_only_on_joints_up_to_it():
    rng = np.random.default_rng(7)
    model = _random_model(rng, 5, 1)
    f = lambda y: clearance_functions(joint_positions(model.base, model.lengths, y),  # noqa: E731
                                      model.obstacle_centers, model.obstacle_radii)[:, 0]
    jac = np.array([_central(lambda y: f(y)[i], model.phi0) for i in range(5)])   # (links, joints)
    assert np.allclose(np.triu(jac, 1), 0, atol=1e-9)
    assert np.all(np.abs(np.diag(jac)) > 0)


@pytest.mark.parametrize("seed", range(4))
def test_hessian_with_obstacles_is_exact(seed):
    rng = np.random.default_rng(200 + seed)
    model = _random_model(rng, int(rng.integers(2, 7)), 2)
    p = model.h + 1
    hess = lyapunov_hessian(model, p, model.phi0)
    fd = np.array([_central(lambda y: lyapunov_gradient(model, p, y)[i], model.phi0, h=1e-5)
                   for i in range(model.n)])
    assert np.max(np.abs(hess - fd)) <= 1e-6 * np.max(np.abs(fd))


def _independent_distances(result, centers):
    """(samples, links, obstacles) distances from each centre to each link of the paper's arm
    at every recorded sample: eq. 1 and the point-segment distance of tests/mathref.py."""
    arm = paper_example().arm
    return np.array([mathref.distances(mathref.positions(arm.base, arm.lengths, y), centers)
                     for y in result.angles])


def _with(obstacle, **kw):
    (c, r) = obstacle
    return paper_example().replace(obstacles=(Obstacle(c, r, **kw),))


@pytest.fixture(scope="module")
def in_the_way():
    return armnav.simulate(_with(IN_THE_WAY))


def test_unobstructed_path_runs_through_the_obstacle():
    r = armnav.simulate(paper_example(), t_final=5.0)
    c, rad = IN_THE_WAY
    assert np.min(_independent_distances(r, [c])) < rad - 0.3
    assert r.min_clearance is None and r.clearance is None


def test_paper_example_goes_around_an_obstacle(in_the_way):
    r = in_the_way
    assert r.status == "reached", r.message
    assert r.switch_times and len(r.switch_times) == 4
    assert r.clearance_kept and r.proof_ok
    assert 0 < r.min_clearance < 0.5      # it does pass close: the obstacle was in the way
    assert r.min_clearance == pytest.approx(float(np.min(r.clearance)), abs=1e-9) or r.min_clearance < np.min(r.clearance)
    # the clearance recomputed from the recorded angles, every link, every sample (MATH.md's
    # formulas in tests/mathref.py, not armnav's)
    c, rad = IN_THE_WAY
    d = _independent_distances(r, [c]) - rad
    assert np.min(d) > 0
    assert np.min(d) == pytest.approx(r.min_clearance, rel=1e-9)
    s = r.summary()
    assert s["min_clearance"] == pytest.approx(r.min_clearance) and s["clearance_kept"] is True
    assert s["n_obstacles"] == 1
    assert "min clearance" in r.report() and "kept" in r.report()


def test_trapped_arm_reports_a_stall_and_stays_clear():
    r = armnav.simulate(_with(TRAP), t_final=100.0)
    assert r.status == "stalled", r.message
    assert "stalled in mode 4" in r.message
    assert r.clearance_kept and r.min_clearance > 0 and r.proof_ok


@pytest.mark.parametrize("obstacles, t_final", [
    ((IN_THE_WAY,), 500.0),
    ((TRAP,), 60.0),
    ((IN_THE_WAY, ((15.0, 26.5), 0.7), ((8.0, 29.6), 0.6)), 500.0),
])
def test_obstacle_runs_agree_between_integrators(obstacles, t_final):
    """Obstacles run compiled (no fallback), with the exact Hessian, and agree with scipy."""
    sc = paper_example(t_final=t_final).replace(obstacles=tuple(Obstacle(c, r) for c, r in obstacles))
    rc = armnav.simulate(sc)
    rs = armnav.simulate(sc, method="scipy")
    assert rc.method == "compiled" and rs.method == "scipy"
    assert rc.status == rs.status and len(rc.switch_times) == len(rs.switch_times)
    np.testing.assert_allclose(rc.switch_times, rs.switch_times, rtol=1e-5)
    np.testing.assert_allclose(rc.end_effector[-1], rs.end_effector[-1], atol=1e-4)
    assert rc.min_clearance == pytest.approx(rs.min_clearance, rel=1e-3)
    assert rc.proof_ok and rs.proof_ok
    # an independent clearance (tests/mathref.py): every link and obstacle, every sample of the compiled run
    d = _independent_distances(rc, [c for c, _ in obstacles]) - np.array([r for _, r in obstacles])
    assert np.min(d) == pytest.approx(rc.min_clearance, rel=1e-9) and np.min(d) > 0


def test_safety_margin_is_kept():
    r = armnav.simulate(_with(IN_THE_WAY, safety=0.3), t_final=5.0)
    assert r.clearance_kept
    assert r.min_clearance > 0.3     # reported to the obstacle itself, kept beyond the safety ring


def test_default_beta():
    assert Obstacle((0, 0), 1).beta == DEFAULT_OBSTACLE_BETA == 1e-2


def test_model_flags_extras():
    assert not Model.from_scenario(paper_example()).has_extras
    m = Model.from_scenario(_with(IN_THE_WAY, safety=0.1))
    assert m.has_extras and m.m == 1
    assert m.obstacle_radii[0] == pytest.approx(0.9)


# -- input ----------------------------------------------------------------------------------

def _data(**obstacle):
    d = paper_example().to_dict()
    d["obstacles"] = [obstacle]
    return d


@pytest.mark.parametrize("obstacle, words", [
    ({"center": [21.5, 20.0], "radius": 0.0}, "`obstacles[0].radius` must be > 0, got 0.0"),
    ({"center": [21.5, 20.0], "radius": -1}, "`obstacles[0].radius` must be > 0"),
    ({"center": [21.5, 20.0], "radius": 1, "beta": 0}, "`obstacles[0].beta` must be > 0"),
    ({"center": [21.5, float("nan")], "radius": 1}, "`obstacles[0].center[1]` must be finite"),
    ({"center": [21.5], "radius": 1}, "`obstacles[0].center` must have 2 entries"),
    ({"center": [21.5, 20.0], "radius": 1, "safety": -0.1}, "`obstacles[0].safety` must be >= 0"),
    ({"center": [21.5, 20.0], "radius": 1, "gain": 1}, "unknown key `obstacles[0].gain`"),
    ({"radius": 1}, "missing key `obstacles[0].center`"),
    ({"center": [6.05, 7.38], "radius": 0.3}, "`obstacles[0]` (centre [6.05, 7.38], radius 0.3) overlaps link 2"),
    ({"center": [24.0, 17.5], "radius": 1.0}, "covers the centre of `LM2`"),
    ({"center": [4.0, 28.0], "radius": 0.6}, "covers the centre of `target`"),
])
def test_bad_obstacles_name_the_field(obstacle, words):
    with pytest.raises(armnav.ScenarioError) as err:
        from_dict(_data(**obstacle))
    assert words in str(err.value)
    assert "\n" not in str(err.value)


def test_obstacle_overlapping_the_arm_names_the_link():
    with pytest.raises(armnav.ScenarioError) as err:
        from_dict(_data(center=[4.7, 7.0], radius=0.4))
    msg = str(err.value)
    assert "`obstacles[0]`" in msg and "overlaps link 1" in msg
    from_dict(_data(center=[4.4, 7.0], radius=0.4))        # 0.6 from link 1: clear
    # the safety margin counts too
    with pytest.raises(armnav.ScenarioError, match="overlaps link 1"):
        from_dict(_data(center=[4.4, 7.0], radius=0.4, safety=0.3))


def test_obstacles_must_be_an_array_of_tables():
    d = paper_example().to_dict()
    d["obstacles"] = {"center": [1, 2], "radius": 1}
    with pytest.raises(armnav.ScenarioError, match=r"\[\[obstacles\]\]"):
        from_dict(d)


def test_toml_round_trip_with_obstacles(tmp_path):
    sc = paper_example().replace(obstacles=(Obstacle((21.5, 20.0), 0.8), Obstacle((14.0, 20.0), 1.0, beta=0.1, safety=0.2)))
    path = tmp_path / "s.toml"
    path.write_text(sc.to_toml())
    back = armnav.load_scenario(path)
    assert back == sc and len(back.obstacles) == 2 and back.obstacles[1].safety == 0.2


def test_rk4_refuses_to_enter_an_obstacle():
    """A stage of RK4 inside the obstacle (every joint margin still positive) is refused,
    naming the link and the obstacle, not returned. At dt = 4e-4 the switch to LM3 (eta = 0.5,
    joint speeds ~1e3 rad/s near t = 0.516) carries link 6 into IN_THE_WAY's disk; at dt >= 1e-3
    the same stage first breaks joint 1's limit, which is another refusal."""
    from armnav.support.errors import DomainError
    with pytest.raises(DomainError) as caught:
        armnav.simulate(_with(IN_THE_WAY), method="rk4", dt=4e-4, t_final=0.6)
    exc = caught.value
    assert "would hit obstacles[0] with link 6 at t = 0.51" in str(exc) and "domain D" not in str(exc), exc
    assert exc.joint == 6 and exc.constraint == "W_6,1 > 0 (obstacles[0])"


def _cli(*args, cwd):
    src = Path(armnav.__file__).resolve().parents[1]
    env = {"PYTHONPATH": str(src), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", "armnav", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=120)


def test_cli_bad_obstacle_is_one_line_and_writes_nothing(tmp_path, capsys, monkeypatch):
    sc = paper_example().to_toml() + "\n[[obstacles]]\ncenter = [21.5, 20.0]\nradius = -2\n"
    (tmp_path / "s.toml").write_text(sc)
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(["run", "s.toml", "--out", "o"], capsys)
    assert code == 2
    assert err.strip().count("\n") == 0 and "`obstacles[0].radius`" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
@pytest.mark.process
def test_cli_reports_clearance_and_draws_obstacles(tmp_path, in_the_way):
    (tmp_path / "s.toml").write_text(_with(IN_THE_WAY).to_toml())
    out = _cli("run", "s.toml", "--out", "o", "--t-final", "3", "--no-plots", cwd=tmp_path)
    assert out.returncode in (0, 1), out.stderr
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["min_clearance"] > 0 and summary["clearance_kept"] is True
    # obstacles appear in the workspace figure and the clearance in the Lyapunov figure
    from matplotlib.patches import Circle
    fig = in_the_way.plot_workspace()
    grey = [p for p in fig.axes[0].patches if isinstance(p, Circle) and tuple(p.center) == IN_THE_WAY[0]]
    assert grey and grey[0].radius == IN_THE_WAY[1]
    fig2 = in_the_way.plot_lyapunov()
    assert any("clearance" in ax.get_title() for ax in fig2.axes)


def test_an_obstacle_beta_that_overflows_is_refused_naming_it():
    """As `control.arm_beta` (issue 27): a barrier weight float64 cannot hold at the start is
    an input error naming it, not a run that fails at t = 0 blaming the lengths."""
    from dataclasses import replace
    from importlib import import_module
    sc = armnav.load_scenario(Path(__file__).resolve().parents[1] / "examples" / "obstacle.toml")
    check = import_module("armnav.run.driver").check
    check(sc)
    big = sc.replace(obstacles=(replace(sc.obstacles[0], beta=1e305),) + sc.obstacles[1:])
    with pytest.raises(armnav.ScenarioError, match=r"^`obstacles\[0\].beta` = 1e\+305 overflows float64"):
        check(big)
