"""Scenario files: round trip, and a clear one-line error for every kind of bad input."""

import copy
import math
import tomllib
import warnings

import pytest

import armnav
from armnav import ScenarioError
from armnav.scenario.loading import from_dict

PAPER_TOML = armnav.paper_example().to_toml()


def base():
    return tomllib.loads(PAPER_TOML)


def test_round_trip(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(PAPER_TOML)
    assert armnav.load_scenario(p) == armnav.paper_example()


def test_examples_file_is_the_paper_example():
    assert armnav.load_scenario("examples/paper.toml") == armnav.paper_example()


def test_degrees_are_offered():
    d = base()
    d["arm"]["angle_unit"] = "deg"
    d["arm"]["initial_angles"] = [90, -150, 140, -140, 140, -140]
    d["arm"]["link1_limit"] = 180 / 7
    d["arm"]["joint_max"] = 160
    sc = from_dict(d)
    assert sc.arm.initial_angles == pytest.approx(armnav.paper_example().arm.initial_angles)
    assert sc.arm.link1_limit == pytest.approx(math.pi / 7)


def _degrees_file(**arm):
    d = base()
    d["arm"].update(angle_unit="deg", initial_angles=[90, -150, 140, -140, 140, -140], link1_limit=180 / 7,
                    joint_max=160)
    d["arm"].update(arm)
    d["arm"] = {k: v for k, v in d["arm"].items() if v is not None}
    return d


@pytest.mark.parametrize("arm, message", [
    (dict(initial_angles=[200, 10, 10]), "got 3: [200.0, 10.0, 10.0] deg"),
    (dict(initial_angles=[170, -150, 140, -140, 140, -140]), "`arm.initial_angles[0]` = 170.0 deg is outside D"),
    (dict(joint_max=120), "= -150.0 deg is outside D: joint 2 needs S_3 = phimax_2 - |phi_2| > 0 (phimax_2 = 120.0 deg)"),
    (dict(link1_limit=100), "`arm.link1_limit` must be < 90.0 deg so that theta < phi_1 < pi - theta is not empty, "
                            "got 100.0 deg"),
    (dict(joint_max=-5), "`arm.joint_max` must be > 0, got -5.0 deg"),
    (dict(joint_max=200), "`arm.joint_max` must be <= 180.0 deg, got 200.0 deg"),
    (dict(link1_limit=None, joint_max=None, angle_limits=[[0, 900]] + [[-170, 170]] * 5),
     "`arm.angle_limits[0]` = [0.0, 900.0] deg must lie inside [-360.0, 360.0] deg"),
    (dict(link1_limit=None, joint_max=None, angle_limits=[[0, 90]] + [[-170, 170]] * 5),
     "`arm.initial_angles[0]` = 90.0 deg is outside D: joint 1 needs S_2 = max_1 - phi_1 > 0 "
     "(`arm.angle_limits[0]` = [0.0, 90.0] deg)"),
])
def test_degrees_files_are_answered_in_degrees(arm, message):
    """A file in degrees is read in radians, but its errors quote the numbers as written."""
    with pytest.raises(ScenarioError) as err:
        from_dict(_degrees_file(**arm))
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_radians_files_are_answered_in_radians():
    d = base()
    d["arm"]["joint_max"] = 4.0
    with pytest.raises(ScenarioError, match=r"must be <= pi, got 4\.0 for joint 2$"):
        from_dict(d)


def test_lists_for_per_joint_values():
    """A list gives each joint (each margin) its own value, in chain order, through the loader,
    the TOML writer and the model the integrators run."""
    import numpy as np
    from armnav.core.lyapunov import joint_velocity
    from armnav.run.model import Model
    from armnav.scenario.schema import joint_box
    gains, taus = [0.05, 0.06, 0.07, 0.08, 0.09, 0.1], [1e-5 * (k + 1) for k in range(7)]
    jmax = [2.7, 2.75, 2.8, 2.85, 2.9]          # all above the paper's |phi_i(0)| <= 5 pi / 6
    d = base()
    d["control"]["gain"], d["control"]["tau"], d["arm"]["joint_max"] = gains, taus, jmax
    sc = from_dict(d)
    assert sc.control.gain == tuple(gains) and sc.control.tau == tuple(taus) and sc.arm.joint_max == tuple(jmax)
    assert from_dict(tomllib.loads(sc.to_toml())) == sc                    # the lists survive the file
    np.testing.assert_array_equal(joint_box(sc.arm)[1:, 1], jmax)
    model, paper = Model.from_scenario(sc), Model.from_scenario(from_dict(base()))
    np.testing.assert_array_equal(model.gain, gains)
    np.testing.assert_array_equal(model.tau, taus)
    np.testing.assert_array_equal(model.joint_max, jmax)
    # eq. 12 joint by joint: with the barriers' weights the paper's, only the gains differ, so
    # each joint's rate is the paper's times its own gain / 0.05
    d = base()
    d["control"]["gain"] = gains
    mixed = Model.from_scenario(from_dict(d))
    phi = np.array(sc.arm.initial_angles)
    np.testing.assert_allclose(joint_velocity(mixed, 1, phi) / joint_velocity(paper, 1, phi),
                               np.array(gains) / 0.05, rtol=1e-12)


def mutate(path, value):
    d = base()
    obj = d
    for k in path[:-1]:
        obj = obj[k]
    if value is KeyError:
        del obj[path[-1]]
    else:
        obj[path[-1]] = value
    return d


BAD = [
    (("arm", "lengths"), [4.2, -1, 4.2, 4.2, 4.2, 4.2], "`arm.lengths[1]` must be > 0, got -1.0"),
    (("arm", "lengths"), [4.2] * 5, "`arm.initial_angles` must have 5 entries"),
    (("arm", "lengths"), "long", "`arm.lengths` must be a list of numbers, got 'long'"),
    (("arm", "base"), [5.0], "`arm.base` must have 2 entries"),
    (("arm", "base"), [5.0, float("nan")], "`arm.base[1]` must be finite, got nan"),
    (("arm", "base"), [5.0, float("inf")], "`arm.base[1]` must be finite, got inf"),
    (("arm", "initial_angles", 0), 0.2, "`arm.initial_angles[0]` = 0.2 is outside D: joint 1 needs S_1 = phi_1 - theta > 0"),
    (("arm", "initial_angles", 0), 3.0, "joint 1 needs S_2 = pi - theta - |phi_1| > 0"),
    (("arm", "initial_angles", 3), -2.9, "`arm.initial_angles[3]` = -2.9 is outside D: joint 4 needs S_5 = phimax_4 - |phi_4| > 0"),
    (("arm", "link1_limit"), 0, "`arm.link1_limit` must be > 0, got 0.0"),
    (("arm", "joint_max"), [2.0, 2.0], "`arm.joint_max` must have 5 entries"),
    (("arm", "joint_max"), True, "`arm.joint_max` must be a number, got True"),
    (("arm", "colour"), "red", "unknown key `arm.colour`"),
    (("arm", "base"), KeyError, "missing key `arm.base`"),
    (("target", "radius"), 0.0, "`target.radius` must be > 0, got 0.0"),
    (("target", "eta"), -0.06, "`target.eta` must be > 0, got -0.06"),
    (("target", "center"), [40.0, 40.0], "`target.center` = [40.0, 40.0] is out of reach"),
    (("landmarks", 1, "eta"), 0, "`LM2.eta` must be > 0, got 0.0"),
    (("landmarks", 2, "center"), [60.0, 5.0], "`LM3.center` = [60.0, 5.0] is out of reach"),
    (("landmarks", 0, "size"), 1, "unknown key `LM1.size`"),
    (("control", "xi"), 0, "`control.xi` must be > 0, got 0.0"),
    (("control", "gain"), [0.05] * 5, "`control.gain` must have 6 entries for a 6-link arm, got 5"),
    (("control", "gain"), "fast", "`control.gain` must be a number, got 'fast'"),
    (("control", "tau"), [1e-5] * 6, "`control.tau` must have 7 entries for a 6-link arm, got 6"),
    (("control", "tau"), -1e-5, "`control.tau` must be > 0, got -1e-05"),
    (("control", "switching"), "fastest", "`control.switching` must be one of reach, paper, got 'fastest'"),
    (("simulation", "t_final"), 0, "`simulation.t_final` must be > 0, got 0.0"),
    (("simulation", "t_final"), -5, "`simulation.t_final` must be > 0, got -5.0"),
    (("simulation", "method"), "rk4", "`simulation.dt` is required with method = \"rk4\""),
    (("simulation", "method"), "euler", "`simulation.method` must be one of auto, compiled, scipy, rk4, got 'euler'"),
    (("simulation", "dt"), -0.1, "`simulation.dt` must be > 0, got -0.1"),
    (("simulation", "stop_on_stall"), "yes", "`simulation.stop_on_stall` must be true or false, got 'yes'"),
    (("simulation",), KeyError, "missing table `[simulation]`"),
    (("extras",), {}, "unknown key `extras`"),
]


@pytest.mark.parametrize("path,value,expected", BAD, ids=[".".join(map(str, b[0])) + f"={b[1]!r}" for b in BAD])
def test_bad_input_is_named(path, value, expected):
    with pytest.raises(ScenarioError) as info:
        from_dict(mutate(path, value))
    msg = str(info.value)
    assert expected in msg
    assert "\n" not in msg


def test_dead_zone():
    d = base()
    d["arm"]["lengths"] = [10.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    d["target"]["center"] = [6.0, 6.0]
    del d["landmarks"]
    with pytest.raises(ScenarioError, match=r"`target.center` = \[6.0, 6.0\] is out of reach: .* inside the dead zone"):
        from_dict(d)


def test_ordering_is_an_error_for_paper_rule_and_a_warning_for_reach():
    d = base()
    d["landmarks"][0], d["landmarks"][1] = d["landmarks"][1], d["landmarks"][0]
    with pytest.warns(armnav.OrderingWarning, match="delta_1 = 15.3412 .* is not less than delta_2 = 13.6808"):
        from_dict(copy.deepcopy(d))
    d["control"]["switching"] = "paper"
    with pytest.raises(ScenarioError, match="`landmarks` break Def. 3's ordering"):
        from_dict(d)


def test_malformed_and_missing_files(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[arm\nbase = 1")
    with pytest.raises(ScenarioError, match="malformed TOML in"):
        armnav.load_scenario(p)
    with pytest.raises(ScenarioError, match="cannot read scenario file"):
        armnav.load_scenario(tmp_path / "nope.toml")


def test_simulate_options_are_checked_before_work(paper):
    with pytest.raises(ScenarioError, match="`dt` is required"):
        armnav.simulate(paper, method="rk4")
    with pytest.raises(ScenarioError, match="`method` must be one of"):
        armnav.simulate(paper, method="euler")
    with pytest.raises(ScenarioError, match="`t_eval` must increase"):
        armnav.simulate(paper, t_eval=[0, 2, 1])
    with pytest.raises(ScenarioError, match="`rtol` must be > 0"):
        armnav.simulate(paper, rtol=0)


def test_one_link_arm_works():
    sc = armnav.Scenario(
        arm=armnav.Arm(base=(0, 0), lengths=(2.0,), initial_angles=(1.0,), link1_limit=0.3, joint_max=()),
        landmarks=(), target=armnav.Landmark((0.0, 2.0), 0.1, 0.5),
        control=armnav.Control(xi=0.1, gain=0.5, tau=1e-3), simulation=armnav.Simulation(t_final=20))
    r = armnav.simulate(sc)
    assert r.status == "reached", r.message
    assert r.final_angles[0] == pytest.approx(math.pi / 2, abs=0.05)


def test_example_files_load():
    ob = armnav.load_scenario("examples/obstacle.toml")
    assert len(ob.obstacles) == 1 and ob.obstacles[0].radius == 0.8
    lim = armnav.load_scenario("examples/speed_limit.toml")
    assert lim.control.max_joint_speed == 1.0


def test_messages_count_landmarks_from_1_as_the_figures_do():
    """LM1 is the first [[landmarks]] table in an error as on the figures; the planner's own
    (auto = true) are a1, a2, .. there too."""
    from armnav.scenario.schema import landmark_label
    d = armnav.paper_example().to_dict()
    d["landmarks"][0]["auto"] = True
    d["landmarks"][2]["radius"] = -1.0
    with pytest.raises(armnav.ScenarioError, match=r"^`LM2.radius` must be > 0"):
        armnav.from_dict(d)
    d["landmarks"][2]["radius"] = 0.5
    sc = armnav.from_dict(d)
    assert [landmark_label(sc, p) for p in range(1, 5)] == ["a1", "LM1", "LM2", "LM3"]
    assert [label for label, _ in sc._disks()] == ["a1", "LM1", "LM2", "LM3", "target"]
