"""URDF export checked with a real URDF library; the JointTrajectory-shaped export."""

import csv
import dataclasses
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import armnav
from armnav.cli import commands as cli
from armnav.present import export
from armnav.core.closed_loop import ModeDynamics
from armnav.core.kinematics import joint_positions
from armnav.run.model import Model


# yourdfpy imports trimesh and networkx (~1.4 s of CPU): the URDF tests take it as a fixture and
# are slow; the quick tier runs the rest of this file without paying for the import
@pytest.fixture(scope="module")
def yourdfpy():
    return pytest.importorskip("yourdfpy")


TOML = """
[arm]
base = [1.0, -2.0]
lengths = [1.0, 0.7, 0.4]
initial_angles = [1.2, -0.3, 0.5]
link1_limit = 0.3
joint_max = [2.5, 1.9]

[[landmarks]]
center = [1.8, -1.0]
radius = 0.2
eta = 0.05

[target]
center = [0.2, -0.6]
radius = 0.2
eta = 0.06

[control]
xi = 0.001
gain = 0.05
tau = 1e-5

[simulation]
t_final = 5.0
"""


# joints 1, 3 and 4 telescope (a prismatic joint on the base, two in a row), 2 and 5 turn
MIXED = TOML.replace("""lengths = [1.0, 0.7, 0.4]
initial_angles = [1.2, -0.3, 0.5]
link1_limit = 0.3
joint_max = [2.5, 1.9]""", """lengths = [1.0, 0.7, 0.4, 0.3, 0.5]
initial_angles = [1.2, -0.3, 0.5, -0.8, 0.4]
link1_limit = 0.3
joint_max = [2.5, 1.9, 1.0, 2.0]
joint_types = ["prismatic", "revolute", "prismatic", "prismatic", "revolute"]
length_limits = [[0.5, 1.5], [0.1, 0.9], [0.2, 0.35]]""")


def _mixed(tmp_path):
    (tmp_path / "m.toml").write_text(MIXED)
    return armnav.load_scenario(tmp_path / "m.toml")


@pytest.fixture(scope="module")
def short_run():
    return armnav.simulate(armnav.paper_example(t_final=5.0))


def _load(tmp_path, sc, **kw):
    import yourdfpy   # the tests that call this take the yourdfpy fixture (it skips without the package)
    path = export.write_urdf(sc, tmp_path / "arm.urdf", **kw)
    return yourdfpy.URDF.load(str(path))


@pytest.mark.parametrize("which", ["paper", "toml"])
@pytest.mark.slow   # the yourdfpy fixture
def test_urdf_forward_kinematics_matches_ours(yourdfpy, tmp_path, which):
    if which == "paper":
        sc = armnav.paper_example()
    else:
        (tmp_path / "s.toml").write_text(TOML)
        sc = armnav.load_scenario(tmp_path / "s.toml")
    robot = _load(tmp_path, sc)
    assert robot.validate()
    n = sc.arm.n
    assert robot.actuated_joint_names == export.joint_names(n)
    limits = export.joint_limits(sc.arm)
    frames = [f"link_{i}" for i in range(1, n + 1)] + ["end_effector"]
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = np.array([rng.uniform(lo, hi) for lo, hi in limits])
        robot.update_cfg(q)
        ours = joint_positions(np.array(sc.arm.base), np.array(sc.arm.lengths), q)   # P_0..P_n
        theirs = np.array([robot.get_transform(f, "world")[:3, 3] for f in frames])
        np.testing.assert_allclose(theirs[:, :2], ours, rtol=0, atol=1e-9)
        np.testing.assert_allclose(theirs[:, 2], 0.0, rtol=0, atol=1e-12)


@pytest.mark.slow   # the yourdfpy fixture
def test_urdf_of_a_mixed_arm_moves_as_the_chain(yourdfpy, tmp_path):
    """Prismatic joints (MATH.md section 10): the URDF's forward kinematics at random states
    (lengths inside their limits) is the chain's, joint by joint."""
    sc = _mixed(tmp_path)
    robot = _load(tmp_path, sc)
    assert robot.validate()
    assert robot.actuated_joint_names == export.joint_names(5)
    types = [robot.joint_map[j].type for j in robot.actuated_joint_names]
    assert types == ["prismatic", "revolute", "prismatic", "prismatic", "revolute"]
    lims = [robot.joint_map[j].limit for j in robot.actuated_joint_names]
    assert [(lims[i].lower, lims[i].upper) for i in (0, 2, 3)] == [(0.5, 1.5), (0.1, 0.9), (0.2, 0.35)]
    assert (lims[1].lower, lims[1].upper) == (-2.5, 2.5) and (lims[4].lower, lims[4].upper) == (-2.0, 2.0)
    # default speeds: 2 pi rad/s, a prismatic joint its stroke per second
    assert [lim.velocity for lim in lims] == pytest.approx([1.0, 2 * math.pi, 0.8, 0.15, 2 * math.pi])
    frames = [f"link_{i}" for i in range(1, 6)] + ["end_effector"]
    rng = np.random.default_rng(11)
    chain = sc.arm.chain
    for _ in range(30):
        q = np.array([rng.uniform(lo, hi) for lo, hi in export.joint_limits(sc.arm)])
        robot.update_cfg(q)
        ours = chain.positions(q)                       # P_0..P_5
        theirs = np.array([robot.get_transform(f, "world")[:3, 3] for f in frames])
        # a revolute link's frame is its joint P_{i-1}, a prismatic link's its end P_i
        at = [i + 1 if i in sc.arm.prismatic else i for i in range(5)] + [5]
        assert at == [1, 1, 3, 4, 4, 5]
        np.testing.assert_allclose(theirs[:, :2], ours[at], rtol=0, atol=1e-9)
        np.testing.assert_allclose(theirs[:, 2], 0.0, rtol=0, atol=1e-12)
        # the drawn telescope: the sleeve (on the parent) from the joint to l_min, the rod
        # ending at the link's end, l_max - l_min long
        for k, (lo, hi) in zip(sc.arm.prismatic, sc.arm.length_limits):
            u = (ours[k + 1] - ours[k]) / q[k]
            parent = "base_link" if k == 0 else f"link_{k}"
            sleeve = robot.link_map[parent].visuals[-1]
            rod = robot.link_map[f"link_{k + 1}"].visuals[0]
            at = lambda link, v: (robot.get_transform(link, "world") @ v.origin)[:2, 3]
            np.testing.assert_allclose(at(parent, sleeve), ours[k] + lo / 2 * u, atol=1e-9)
            np.testing.assert_allclose(at(f"link_{k + 1}", rod), ours[k + 1] - (hi - lo) / 2 * u, atol=1e-9)
            assert sleeve.geometry.box.size[0] == lo and rod.geometry.box.size[0] == pytest.approx(hi - lo)
    # the speed limits of the scenario, and one per joint given
    fast = sc.replace(control=dataclasses.replace(sc.control, max_joint_speed=3.0, max_length_speed=0.25))
    robot = yourdfpy.URDF.load(str(export.write_urdf(fast, tmp_path / "fast.urdf")))
    assert [robot.joint_map[j].limit.velocity for j in robot.actuated_joint_names] == [0.25, 3.0, 0.25, 0.25, 3.0]
    # a per-joint max_joint_speed with max_length_speed: the integrators' limits (the latter wins)
    lists = sc.replace(control=dataclasses.replace(sc.control, max_joint_speed=[1.0, 2.0, 3.0, 4.0, 5.0],
                                                   max_length_speed=0.5))
    assert export._velocity_limits(lists, None) == (0.5, 2.0, 0.5, 0.5, 5.0)
    assert tuple(lists.control.joint_speed_limits([True, False, True, True, False])) == (0.5, 2.0, 0.5, 0.5, 5.0)
    robot = _load(tmp_path, sc, velocity=[1, 2, 3, 4, 5])
    assert [robot.joint_map[j].limit.velocity for j in robot.actuated_joint_names] == [1, 2, 3, 4, 5]
    with pytest.raises(armnav.ScenarioError, match=r"`velocity\[2\]` must be a finite number > 0 \(m/s\), got -3"):
        export.urdf(sc, velocity=[1, 2, -3, 4, 5])


def test_urdf_in_bullet_when_installed(tmp_path):
    """A second loader (Bullet, not in the test extra: its wheel is ~100 MB) where it is there."""
    p = pytest.importorskip("pybullet")
    sc = armnav.paper_example()
    path = export.write_urdf(sc, tmp_path / "arm.urdf")
    cid = p.connect(p.DIRECT)
    try:
        rid = p.loadURDF(str(path), useFixedBase=True, physicsClientId=cid)
        names = [p.getJointInfo(rid, j, physicsClientId=cid)[1].decode()
                 for j in range(p.getNumJoints(rid, physicsClientId=cid))]
        revolute = [names.index(j) for j in export.joint_names(6)]
        rng = np.random.default_rng(3)
        for _ in range(10):
            q = np.array([rng.uniform(lo, hi) for lo, hi in export.joint_limits(sc.arm)])
            for j, v in zip(revolute, q):
                p.resetJointState(rid, j, v, physicsClientId=cid)
            ours = joint_positions(np.array(sc.arm.base), np.array(sc.arm.lengths), q)
            frames = revolute + [names.index("end_effector_joint")]
            theirs = np.array([p.getLinkState(rid, j, computeForwardKinematics=True, physicsClientId=cid)[4]
                               for j in frames])
            np.testing.assert_allclose(theirs[:, :2], ours, rtol=0, atol=1e-5)   # Bullet keeps floats
    finally:
        p.disconnect(cid)


@pytest.mark.slow   # the yourdfpy fixture
def test_urdf_joint_limits_read_back(yourdfpy, tmp_path):
    sc = armnav.paper_example()
    robot = _load(tmp_path, sc)
    theta, phimax = math.pi / 7, 8 * math.pi / 9
    lims = [robot.joint_map[j].limit for j in robot.actuated_joint_names]
    assert lims[0].lower == theta and lims[0].upper == math.pi - theta
    for lim in lims[1:]:
        assert lim.lower == -phimax and lim.upper == phimax
    for j in robot.actuated_joint_names:
        assert robot.joint_map[j].type == "revolute"
        np.testing.assert_allclose(robot.joint_map[j].axis, [0, 0, 1])
        assert robot.joint_map[j].limit.velocity == export.DEFAULT_VELOCITY
        assert robot.joint_map[j].limit.effort > 0


@pytest.mark.slow   # the yourdfpy fixture
def test_urdf_velocity_limit_from_scenario_or_argument(yourdfpy, tmp_path):
    sc = armnav.paper_example()
    robot = _load(tmp_path, sc, velocity=3.5)
    assert {robot.joint_map[j].limit.velocity for j in robot.actuated_joint_names} == {3.5}
    # a scenario with [control] max_joint_speed (a later feature): read it when there
    fake = SimpleNamespace(arm=sc.arm, control=SimpleNamespace(max_joint_speed=1.25))
    fake.arms = (fake,)   # the K >= 1 arms interface: one arm is its own and only arm
    fake.polygons = fake.walls = ()   # and no shapes (MATH.md section 12)
    robot = yourdfpy.URDF.load(str(export.write_urdf(fake, tmp_path / "fake.urdf")))
    assert {robot.joint_map[j].limit.velocity for j in robot.actuated_joint_names} == {1.25}
    with pytest.raises(armnav.ScenarioError, match="`velocity`"):
        export.urdf(sc, velocity=-1)


def test_trajectory_shape_and_values(tmp_path, short_run):
    res = short_run
    jpath, cpath = res.write_trajectory(tmp_path / "traj.json", rate=10)
    assert cpath == tmp_path / "traj.csv"
    msg = json.loads(jpath.read_text())
    assert set(msg) == {"header", "joint_names", "points"}
    assert msg["joint_names"] == [f"joint_{i}" for i in range(1, 7)]
    pts = msg["points"]
    assert len(pts) == 51                                        # 0, 0.1, ..., 5.0
    times = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in pts])
    np.testing.assert_allclose(times, np.arange(51) / 10, atol=1e-9)
    assert all(0 <= p["time_from_start"]["nanosec"] < 10**9 for p in pts)
    pos = np.array([p["positions"] for p in pts])
    vel = np.array([p["velocities"] for p in pts])
    np.testing.assert_allclose(pos, res.at(np.arange(51) / 10), rtol=0, atol=1e-12)   # dense output
    np.testing.assert_allclose(pos[0], res.angles[0], atol=1e-12)
    model = Model.from_scenario(res.scenario)
    for k in (0, 3, 6, 12, 50):                                  # modes 1, 1, 4, 5, 5 on this run
        p = 1 + sum(s <= times[k] for s in res.switch_times)
        np.testing.assert_allclose(vel[k], ModeDynamics(model, p).fun(times[k], pos[k]), rtol=1e-12)
    # the CSV holds the same numbers
    with cpath.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == (["time_from_start"] + [f"joint_{i}_position" for i in range(1, 7)]
                       + [f"joint_{i}_velocity" for i in range(1, 7)])
    table = np.array(rows[1:], float)
    np.testing.assert_array_equal(table[:, 0], np.arange(51) / 10)
    np.testing.assert_array_equal(table[:, 1:7], pos)
    np.testing.assert_array_equal(table[:, 7:], vel)


def test_trajectory_of_a_mixed_arm_names_lengths(tmp_path):
    sc = _mixed(tmp_path).replace(simulation=armnav.Simulation(t_final=2.0))
    res = armnav.simulate(sc)
    jpath, cpath = res.write_trajectory(tmp_path / "traj.json", rate=10)
    msg = json.loads(jpath.read_text())
    assert msg["joint_names"] == export.joint_names(5) and len(msg["points"]) == 21
    pos = np.array([p["positions"] for p in msg["points"]])
    vel = np.array([p["velocities"] for p in msg["points"]])
    np.testing.assert_allclose(pos, res.at(np.arange(21) / 10), rtol=0, atol=1e-12)
    np.testing.assert_allclose(pos[0], sc.arm.initial_state, atol=1e-12)   # lengths 1.0, 0.4, 0.3
    model = Model.from_scenario(sc)
    for k in (0, 5, 20):
        p = 1 + sum(s <= k / 10 for s in res.switch_times)
        np.testing.assert_allclose(vel[k], ModeDynamics(model, p).fun(k / 10, pos[k]), rtol=1e-12)
    with cpath.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["time_from_start", "joint_1_length", "joint_2_position", "joint_3_length", "joint_4_length",
                       "joint_5_position", "joint_1_length_velocity", "joint_2_velocity", "joint_3_length_velocity",
                       "joint_4_length_velocity", "joint_5_velocity"]
    table = np.array(rows[1:], float)
    np.testing.assert_array_equal(table[:, 1:6], pos)
    np.testing.assert_array_equal(table[:, 6:], vel)
    assert np.all((table[:, 1] > 0.5) & (table[:, 1] < 1.5))   # inside length_limits
    # the CLI writes it for a prismatic scenario too
    (tmp_path / "short.toml").write_text(MIXED.replace("t_final = 5.0", "t_final = 1.0"))
    assert cli.main(["run", str(tmp_path / "short.toml"), "--no-plots", "--out", str(tmp_path / "o"),
                     "--trajectory", str(tmp_path / "t" / "traj.json"), "--rate", "4"]) in (0, 1)
    assert len(json.loads((tmp_path / "t" / "traj.json").read_text())["points"]) == 5


def test_trajectory_velocities_integrate_to_the_positions(short_run):
    """A coarse check that the velocities are the time derivative of the positions."""
    times, pos, vel = export.sample(short_run, rate=200)
    late = times > 2.0                                           # past the fast switches
    d = np.gradient(pos[late], times[late], axis=0)
    np.testing.assert_allclose(d[1:-1], vel[late][1:-1], rtol=2e-2, atol=1e-6)


@pytest.mark.slow   # the yourdfpy fixture
def test_cli_export_and_trajectory(yourdfpy, tmp_path, capsys):
    (tmp_path / "s.toml").write_text(TOML)
    assert cli.main(["export", str(tmp_path / "s.toml"), "--urdf", str(tmp_path / "u" / "arm.urdf")]) == 0
    robot = yourdfpy.URDF.load(str(tmp_path / "u" / "arm.urdf"))
    assert robot.robot.name == "s" and len(robot.actuated_joint_names) == 3
    code = cli.main(["run", str(tmp_path / "s.toml"), "--no-plots", "--out", str(tmp_path / "o"),
                     "--trajectory", str(tmp_path / "t" / "traj.json"), "--rate", "4"])
    assert code in (0, 1)
    msg = json.loads((tmp_path / "t" / "traj.json").read_text())
    assert len(msg["points"]) == 21 and (tmp_path / "t" / "traj.csv").exists()


@pytest.mark.parametrize("argv, field", [
    (["export", "MISSING.toml", "--urdf", "{d}/arm.urdf"], "MISSING.toml"),
    (["export", "--urdf", "{d}/arm.urdf", "--velocity-limit", "0"], "`--velocity-limit`"),
    (["run", "--out", "{d}/o", "--trajectory", "{d}/traj.txt"], "`--trajectory`"),
    (["run", "--out", "{d}/o", "--trajectory", "{d}/traj.json", "--rate", "0"], "`--rate`"),
    (["run", "--out", "{d}/o", "--rate", "5"], "`--rate`"),
])
def test_cli_bad_input_one_line_nothing_written(tmp_path, capsys, argv, field):
    argv = [a.format(d=tmp_path) for a in argv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and field in err
    assert list(Path(tmp_path).iterdir()) == []


def test_velocity_limit_holds_for_the_mjcf_too(tmp_path):
    from armnav.cli.commands import main
    a, b = tmp_path / "a.xml", tmp_path / "b.xml"
    assert main(["export", "--mjcf", str(a)]) == 0
    assert main(["export", "--mjcf", str(b), "--velocity-limit", "1.5"]) == 0
    assert "ctrlrange" not in a.read_text()
    text = b.read_text()
    assert text.count('ctrlrange="-1.5 1.5"') == 6
    # the default torque limits are sized for the rated speed given
    import re
    ta = [float(x) for x in re.findall(r'forcerange="-([0-9.e+-]+)', a.read_text())]
    tb = [float(x) for x in re.findall(r'forcerange="-([0-9.e+-]+)', text)]
    assert all(y < x for x, y in zip(ta, tb))


def test_the_same_path_for_urdf_and_mjcf_is_an_input_error(tmp_path, capsys):
    from armnav.cli.commands import main
    x = tmp_path / "x"
    assert main(["export", "--urdf", str(x), "--mjcf", str(tmp_path / "." / "x")]) == 2
    err = capsys.readouterr().err
    assert "name the same file" in err and err.count("\n") == 1 and not x.exists()


@pytest.mark.parametrize("value", ["inf", "nan"])
def test_a_velocity_limit_that_is_not_finite_says_so(tmp_path, capsys, value):
    """Issue 27: `--velocity-limit inf` said "must be a number > 0, got inf"."""
    assert cli.main(["export", "--urdf", str(tmp_path / "a.urdf"), "--velocity-limit", value]) == 2
    assert f"`--velocity-limit` must be a finite number > 0 (rad/s), got {value}" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
