"""K >= 1 arms through the exports and the MuJoCo loop (issue 25): the URDF and MJCF of several
arms (one model, a base per arm, every name saying its arm), read back by a real parser and by
MuJoCo; the joint trajectory of several arms; `armnav physics` with two arms."""

import csv
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import armnav
from armnav.cli import commands as cli
from armnav.physics.mjcf import mjcf
from armnav.present.export import urdf
from armnav.scenario.loading import load_scenario

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
FILES = {2: EXAMPLES / "two_arms.toml", 3: EXAMPLES / "three_arms.toml"}


def _poses(sc, rng):
    """The start and a random pose of every arm inside its joint box (stacked per arm)."""
    from armnav.scenario.schema import state_box
    out = [[one.arm.initial_state for one in sc.arms]]
    for _ in range(3):
        out.append([np.array([rng.uniform(lo, hi) for lo, hi in state_box(one.arm)]) for one in sc.arms])
    return out


def _urdf_chain_points(root, prefix, q):
    """The points (base, joints, end effector) of arm ``prefix`` in the parsed URDF at joint
    angles q, by composing its joints' origins in the plane (every joint turns about z)."""
    joints = {j.get("name"): j for j in root.findall("joint")}
    base = joints[f"{prefix}base_joint"]
    assert base.find("parent").get("link") == "world" and base.find("child").get("link") == f"{prefix}base_link"
    x, y, _ = (float(v) for v in base.find("origin").get("xyz").split())
    pts, heading, parent, i = [(x, y)], 0.0, f"{prefix}base_link", 1
    while f"{prefix}joint_{i}" in joints:
        j = joints[f"{prefix}joint_{i}"]
        assert j.get("type") == "revolute" and j.find("parent").get("link") == parent
        ox = float(j.find("origin").get("xyz").split()[0])
        x, y = x + ox * math.cos(heading), y + ox * math.sin(heading)
        if i > 1:
            pts.append((x, y))
        heading += float(j.find("origin").get("rpy").split()[2]) + q[i - 1]
        parent = j.find("child").get("link")
        i += 1
    end = joints[f"{prefix}end_effector_joint"]
    assert end.find("parent").get("link") == parent
    ox = float(end.find("origin").get("xyz").split()[0])
    pts.append((x + ox * math.cos(heading), y + ox * math.sin(heading)))
    return np.array(pts), i - 1


@pytest.mark.parametrize("k", [2, 3])
def test_urdf_of_several_arms_is_one_robot_a_base_and_a_chain_per_arm(k):
    sc = load_scenario(FILES[k])
    root = ET.fromstring(urdf(sc, name="cell"))
    assert root.tag == "robot" and root.get("name") == "cell"
    links = {e.get("name") for e in root.findall("link")}
    joints = [e.get("name") for e in root.findall("joint")]
    assert len(joints) == len(set(joints)) and len(links) == len(root.findall("link"))   # no name twice
    revolute = [j.get("name") for j in root.findall("joint") if j.get("type") == "revolute"]
    assert revolute == [f"arm{a + 1}_joint_{i}" for a, one in enumerate(sc.arms) for i in range(1, one.arm.n + 1)]
    assert "world" in links and {f"arm{a}_base_link" for a in range(1, k + 1)} <= links
    rng = np.random.default_rng(3)
    for pose in _poses(sc, rng):
        for a, (one, q) in enumerate(zip(sc.arms, pose)):
            pts, n = _urdf_chain_points(root, f"arm{a + 1}_", q)
            assert n == one.arm.n
            np.testing.assert_allclose(pts, one.arm.chain.positions(q), atol=1e-12)
    # each arm's joint limits are its own box
    for a, one in enumerate(sc.arms):
        for i, (lo, hi) in enumerate(armnav.present.export.joint_limits(one.arm), start=1):
            lim = root.find(f"joint[@name='arm{a + 1}_joint_{i}']/limit")
            assert (float(lim.get("lower")), float(lim.get("upper"))) == (lo, hi)


@pytest.mark.parametrize("k", [2, 3])
def test_mjcf_of_several_arms_loads_in_mujoco_and_moves_as_the_chains(k):
    mujoco = pytest.importorskip("mujoco")
    sc = load_scenario(FILES[k])
    model = mujoco.MjModel.from_xml_string(mjcf(sc))
    n = [one.arm.n for one in sc.arms]
    assert model.njnt == model.nu == sum(n)
    assert [model.joint(j).name for j in range(model.njnt)] == [
        f"arm{a + 1}_joint_{i}" for a in range(k) for i in range(1, n[a] + 1)]
    assert [model.actuator(j).name for j in range(model.nu)] == [
        f"arm{a + 1}_motor_{i}" for a in range(k) for i in range(1, n[a] + 1)]
    data = mujoco.MjData(model)
    rng = np.random.default_rng(5)
    for pose in _poses(sc, rng):
        data.qpos[:] = np.concatenate(pose)
        mujoco.mj_forward(model, data)
        for a, (one, q) in enumerate(zip(sc.arms, pose)):
            pts = one.arm.chain.positions(q)
            np.testing.assert_allclose(data.body(f"arm{a + 1}_base_link").xpos[:2], one.arm.base, atol=1e-12)
            np.testing.assert_allclose(data.site(f"arm{a + 1}_end_effector").xpos[:2], pts[-1], atol=1e-9)
            for i in range(2, one.arm.n + 1):   # joint i sits at link i's body origin
                np.testing.assert_allclose(data.body(f"arm{a + 1}_link_{i}").xpos[:2], pts[i - 1], atol=1e-9)
    for a, one in enumerate(sc.arms):   # every arm's own landmarks and target
        assert model.site(f"arm{a + 1}_target").pos[:2].tolist() == list(one.target.center)
        for i, lm in enumerate(one.landmarks, start=1):
            assert model.site(f"arm{a + 1}_landmark_{i}").pos[:2].tolist() == list(lm.center)


def test_export_cli_writes_several_arms_and_a_velocity_list_splits_per_arm(tmp_path, capsys):
    mujoco = pytest.importorskip("mujoco")
    u, m = tmp_path / "cell.urdf", tmp_path / "cell.xml"
    assert cli.main(["export", str(FILES[3]), "--urdf", str(u), "--mjcf", str(m), "--velocity-limit", "1.5"]) == 0
    root = ET.parse(u).getroot()
    assert root.get("name") == "three_arms"
    assert {float(lim.get("velocity")) for lim in root.iter("limit")} == {1.5}
    assert mujoco.MjModel.from_xml_path(str(m)).nu == 9
    sc = load_scenario(FILES[2])
    text = urdf(sc, velocity=[1, 2, 3, 4, 5, 6])
    vel = [float(ET.fromstring(text).find(f"joint[@name='arm{a}_joint_{i}']/limit").get("velocity"))
           for a in (1, 2) for i in (1, 2, 3)]
    assert vel == [1, 2, 3, 4, 5, 6]
    with pytest.raises(armnav.ScenarioError, match="`velocity` must be one number or 6"):
        urdf(sc, velocity=[1, 2, 3])


def test_trajectory_of_several_arms_names_each_arms_joints_and_follows_the_run(tmp_path):
    sc = load_scenario(FILES[2])
    result = armnav.simulate(sc, t_final=4.0)
    path, csv_path = result.write_trajectory(tmp_path / "traj.json", 50)
    msg = json.loads(path.read_text())
    names = [j.get("name") for j in ET.fromstring(urdf(sc)).findall("joint") if j.get("type") == "revolute"]
    assert msg["joint_names"] == names == [f"arm{a}_joint_{i}" for a in (1, 2) for i in (1, 2, 3)]
    rows = list(csv.reader(csv_path.open()))
    assert rows[0] == (["time_from_start"] + [f"{j}_position" for j in names] + [f"{j}_velocity" for j in names])
    data = np.array(rows[1:], float)
    times, pos, vel = data[:, 0], data[:, 1:7], data[:, 7:]
    assert len(times) == 201 and times[-1] == pytest.approx(4.0)
    np.testing.assert_allclose(pos, result.at(times), rtol=0, atol=1e-12)
    # each arm's columns are its own record's
    np.testing.assert_allclose(pos[:, 3:], result.arms[1].at(times), rtol=0, atol=1e-12)
    # the velocities are the run's right-hand side: they integrate to the positions, every arm
    late = (times > 1.0) & (times < 3.9)   # past arm 1's switch at t = 0.71
    h = 1e-4
    d = (result.at(times[late] + h) - result.at(times[late] - h)) / (2 * h)
    np.testing.assert_allclose(d, vel[late], rtol=1e-3, atol=1e-5)


def test_run_trajectory_cli_of_several_arms(tmp_path, capsys):
    code = cli.main(["run", str(FILES[2]), "--t-final", "1", "--no-plots", "--no-progress", "--out",
                     str(tmp_path / "o"), "--trajectory", str(tmp_path / "t" / "traj.json"), "--rate", "10"])
    assert code in (0, 1)
    msg = json.loads((tmp_path / "t" / "traj.json").read_text())
    assert msg["joint_names"][0] == "arm1_joint_1" and msg["joint_names"][-1] == "arm2_joint_3"
    assert len(msg["points"]) == 11 and len(msg["points"][0]["positions"]) == 6
    head = next(csv.reader((tmp_path / "t" / "traj.csv").open()))
    assert head[1] == "arm1_joint_1_position" and head[-1] == "arm2_joint_3_velocity"


@pytest.mark.slow
def test_physics_of_two_arms_reaches_and_reports_every_arm(tmp_path, capsys):
    """Two arms in one MuJoCo model, driven by the composite's commands: each reaches as in the
    kinematic run, its physical path close to its kinematic one, and the arms stay apart."""
    pytest.importorskip("mujoco")
    out = tmp_path / "out"
    code = cli.main(["physics", str(FILES[2]), "--t-final", "10", "--out", str(out), "--no-progress"])
    report = capsys.readouterr().out
    s = json.loads((out / "summary.json").read_text())
    assert code == 0 and s["status"] == "reached" and s["n_arms"] == 2 and len(s["arms"]) == 2
    assert s["kinematic"]["status"] == "reached"
    for a, arm in enumerate(s["arms"]):
        assert arm["status"] == "reached" and arm["kinematic"]["status"] == "reached", a
        assert arm["path_distance"] < 0.01 * arm["arm_length"]
        assert arm["time_to_target"] == pytest.approx(arm["kinematic"]["time_to_target"], abs=0.1)
        assert len(arm["max_torque"]) == 3 and 0 < arm["max_torque_fraction"] <= 1
        assert len(arm["switch_times"]) == len(arm["kinematic"]["switch_times"])
    assert s["arms"][0]["switch_times"][0] == pytest.approx(s["arms"][0]["kinematic"]["switch_times"][0], abs=0.05)
    # the physical arms keep r_a + r_b apart, about as the kinematic ones do
    assert 0 < s["min_arm_clearance"] and s["min_arm_clearance"] == pytest.approx(
        s["kinematic"]["min_arm_clearance"], abs=0.01)
    assert s["domain_kept"] and s["arm_clearance_at"]["arm"] in (1, 2)
    rows = list(csv.reader((out / "trajectory.csv").open()))
    assert rows[0][:5] == ["t", "arm1_mode", "arm1_x", "arm1_y", "arm1_phi_1"] and rows[0][-1] == "arm2_phi_3"
    assert float(rows[-1][0]) == pytest.approx(10.0) and rows[-1][1] == "2" and rows[-1][7] == "1"
    for name in ("workspace.png", "angles.png", "tracking.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "arm 1:" in report and "arm 2:" in report and "min arm-to-arm clearance" in report
    import mujoco
    assert mujoco.MjModel.from_xml_path(str(out / "arm.xml")).nu == 6


@pytest.mark.slow
def test_physics_of_two_arms_with_weak_motors_fails_honestly(tmp_path):
    """Motors too weak for the commands: the physical arms lag their kinematic paths; an arm that
    does not reach is never reported as reached, and the composite says which arm."""
    pytest.importorskip("mujoco")
    from armnav.physics import PhysicsSpec, run_physics
    sc = load_scenario(FILES[2])
    run = run_physics(sc, PhysicsSpec(torque_limit=1e-4), t_final=3.0)
    assert run.status != "reached" and run.n_arms == 2
    assert all(r.status != "reached" for r in run.arms)
    assert run.message.startswith("arm ")
    assert all(r.time_to_target is None for r in run.arms)
