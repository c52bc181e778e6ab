"""The paper's RK4: order ~4 on a non-stiff case, and it refuses to leave D."""

import numpy as np
import pytest

import armnav
from armnav.scenario import Arm, Control, Landmark, Scenario, Simulation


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
