"""The paper's RK4: order ~4 on a non-stiff case, and it refuses to leave D."""

from pathlib import Path

import numpy as np
import pytest

import armnav
from armnav.scenario.schema import Arm, Control, Landmark, Scenario, Simulation


def gentle():
    """A 3-link arm with small gains: non-stiff, smooth, no switch in the window."""
    return Scenario(
        arm=Arm(base=(0.0, 0.0), lengths=(1.0, 1.0, 1.0), initial_angles=(1.2, 0.5, -0.4),
                link1_limit=0.3, joint_max=2.8),
        landmarks=(),
        target=Landmark((-1.0, 2.0), 0.05, 0.1),
        control=Control(xi=0.1, gain=0.5, tau=1e-3),
        simulation=Simulation(t_final=2.0),
    )


def test_rk4_converges_with_order_four():
    sc = gentle()
    ref = armnav.simulate(sc, method="scipy", rtol=1e-12, atol=1e-14, t_eval=[2.0]).angles[-1]
    dts = np.array([0.2, 0.1, 0.05, 0.025])
    errs = [np.max(np.abs(armnav.simulate(sc, method="rk4", dt=dt).angles[-1] - ref)) for dt in dts]
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert 3.6 < slope < 4.4, (slope, errs)


@pytest.mark.slow
def test_rk4_agrees_with_adaptive_path_on_the_paper_example(paper):
    r = armnav.simulate(paper, method="rk4", dt=2e-4, t_final=1.5)
    ref = armnav.simulate(paper, t_final=1.5)
    # dt = 2e-4 is near RK4's stability limit after the switch to LM3 (eta = 0.5)
    np.testing.assert_allclose(r.switch_times, ref.switch_times, rtol=5e-4)
    np.testing.assert_allclose(r.final_end_effector, ref.final_end_effector, atol=2e-3)
    assert r.method == "rk4"


def test_rk4_stops_instead_of_leaving_domain(paper):
    with pytest.raises(armnav.DomainError) as info:
        armnav.simulate(paper, method="rk4", dt=0.01)
    e = info.value
    msg = str(e)
    assert "joint" in msg and "S_" in msg and "smaller `dt`" in msg and "auto" in msg
    assert e.t == pytest.approx(0.01) and e.joint >= 1 and e.constraint.startswith("S_")


def test_swept_slack_is_a_sound_bound_of_a_straight_move():
    """Where ``swept_slack`` > 0 no point of any link, moving straight, comes within R of any
    centre, moving straight too (brute force over the move and the link); a link swept right
    through a disk has slack <= 0 although both its ends are clear; a common translation keeps
    the clearance."""
    from armnav.core.clearance import distances, swept_slack
    rng = np.random.default_rng(19)
    s = np.linspace(0.0, 1.0, 201)
    for _ in range(100):
        p0 = rng.uniform(-2, 2, (4, 2))
        p1 = p0 + rng.normal(0, 0.3, (4, 2))
        c0 = rng.uniform(-2, 2, (2, 2))
        c1 = c0 + rng.normal(0, 0.3, (2, 2))
        radii = rng.uniform(0.05, 0.3, 2)
        slack = swept_slack(p0, p1, c0, c1, radii)
        for tau in np.linspace(0.0, 1.0, 21):
            p, c = p0 + tau * (p1 - p0), c0 + tau * (c1 - c0)
            pts = p[:-1, None, :] + s[None, :, None] * (p[1:] - p[:-1])[:, None, :]      # (n, 201, 2)
            d = np.min(np.linalg.norm(pts[:, :, None, :] - c[None, None], axis=-1), axis=1) - radii
            assert np.all(d[slack > 0] > -1e-12)
    p0 = np.array([[0.0, 0.0], [1.0, 1.0]])   # one link, swept from left of the disk to its right
    p1 = p0 + [2.0, 0.0]
    c = np.array([[1.5, 0.5]])
    assert np.all(distances(p0, c) > 0.2) and np.all(distances(p1, c) > 0.2)
    assert swept_slack(p0, p1, c, c, np.array([0.2]))[0, 0] <= 0
    shift = np.array([0.7, -0.4])
    assert swept_slack(p0, p0 + shift, c, c + shift, np.array([0.2]))[0, 0] == pytest.approx(
        float(distances(p0, c)[0, 0]) - 0.2, abs=1e-12)


def test_rk4_does_not_return_a_path_that_jumps_into_an_obstacle():
    """examples/obstacle.toml at dt = 2e-4: every RK4 stage is clear, but at the switch near
    t = 0.516 a step's dense output (what the Result reports between steps) went 0.43 deep into
    the obstacle. The check of every step (a straight-move bound, then halves of the step) refuses
    it, naming the link and the obstacle; the compiled path keeps a clearance of 0.032 there."""
    from armnav.support.errors import DomainError
    sc = armnav.load_scenario(Path(__file__).resolve().parents[1] / "examples" / "obstacle.toml")
    with pytest.raises(DomainError, match=r"would hit obstacles\[0\] with link 6 at t = 0\.51") as err:
        armnav.simulate(sc, method="rk4", dt=2e-4, t_final=0.6)
    assert err.value.joint == 6 and err.value.constraint == "W_6,1 > 0 (obstacles[0])"
