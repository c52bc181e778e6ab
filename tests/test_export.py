"""URDF export checked with a real URDF library; the JointTrajectory-shaped export."""

import csv
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import armnav
from armnav import cli, export
from armnav.dynamics import ModeDynamics
from armnav.kinematics import joint_positions
from armnav.model import Model

yourdfpy = pytest.importorskip("yourdfpy")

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


@pytest.fixture(scope="module")
def short_run():
    return armnav.simulate(armnav.paper_example(t_final=5.0))


def _load(tmp_path, sc, **kw):
    path = export.write_urdf(sc, tmp_path / "arm.urdf", **kw)
    return yourdfpy.URDF.load(str(path))


@pytest.mark.parametrize("which", ["paper", "toml"])
def test_urdf_forward_kinematics_matches_ours(tmp_path, which):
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


def test_urdf_joint_limits_read_back(tmp_path):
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


def test_urdf_velocity_limit_from_scenario_or_argument(tmp_path):
    sc = armnav.paper_example()
    robot = _load(tmp_path, sc, velocity=3.5)
    assert {robot.joint_map[j].limit.velocity for j in robot.actuated_joint_names} == {3.5}
    # a scenario with [control] max_joint_speed (a later feature): read it when there
    fake = SimpleNamespace(arm=sc.arm, control=SimpleNamespace(max_joint_speed=1.25))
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


def test_trajectory_velocities_integrate_to_the_positions(short_run):
    """A coarse check that the velocities are the time derivative of the positions."""
    times, pos, vel = export.sample(short_run, rate=200)
    late = times > 2.0                                           # past the fast switches
    d = np.gradient(pos[late], times[late], axis=0)
    np.testing.assert_allclose(d[1:-1], vel[late][1:-1], rtol=2e-2, atol=1e-6)


def test_cli_export_and_trajectory(tmp_path, capsys):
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
    from armnav.cli import main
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
    from armnav.cli import main
    x = tmp_path / "x"
    assert main(["export", "--urdf", str(x), "--mjcf", str(tmp_path / "." / "x")]) == 2
    err = capsys.readouterr().err
    assert "name the same file" in err and err.count("\n") == 1 and not x.exists()
