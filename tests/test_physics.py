"""The rigid-body arm: MJCF export checked with MuJoCo itself, the closed loop, [physics] input."""

import csv
import json
import math
import sys

import numpy as np
import pytest

import armnav
from armnav.cli import commands as cli
from armnav.support.errors import ScenarioError
from armnav.core.kinematics import joint_positions
from armnav.physics.mjcf import mjcf
from armnav.scenario.physics_table import PhysicsSpec, capsule, resolve

mujoco = pytest.importorskip("mujoco")

SHORT = """
[arm]
base = [0.3, -0.2]
lengths = [0.5, 0.4, 0.3]
initial_angles = [1.2, -0.6, 0.9]
link1_limit = 0.3
joint_max = 2.6

[[landmarks]]
center = [1.1, 0.55]
radius = 0.05
eta = 0.5

[target]
center = [1.2, 0.1]
radius = 0.2
eta = 0.5

[control]
xi = 0.01
gain = 20.0
tau = 1e-4
max_joint_speed = 1.0

[simulation]
t_final = 3.0
"""


def short(tmp_path, physics: str = "", text: str = SHORT):
    p = tmp_path / "short.toml"
    p.write_text(text + ("\n[physics]\n" + physics if physics else ""))
    return p


def _model(sc, spec=None):
    return mujoco.MjModel.from_xml_string(mjcf(sc, spec))


def test_mjcf_forward_kinematics_matches_armnav(paper, tmp_path):
    rng = np.random.default_rng(7)
    for sc in (paper, armnav.load_scenario(short(tmp_path))):
        m = _model(sc)
        d = mujoco.MjData(m)
        arm = sc.arm
        assert [m.joint(i).name for i in range(m.njnt)] == [f"joint_{i}" for i in range(1, arm.n + 1)]
        lims = armnav.present.export.joint_limits(arm)
        assert np.allclose(m.jnt_range, lims, rtol=0, atol=0)
        assert np.all(m.jnt_axis == [0, 0, 1])
        for _ in range(20):
            phi = np.array([rng.uniform(lo, hi) for lo, hi in lims])
            d.qpos[:] = phi
            mujoco.mj_kinematics(m, d)
            pts = joint_positions(np.array(arm.base), np.array(arm.lengths), phi)
            bodies = np.array([d.body(f"link_{i}").xpos for i in range(1, arm.n + 1)])
            assert np.max(np.abs(bodies[:, :2] - pts[:-1])) < 1e-9 and np.max(np.abs(bodies[:, 2])) < 1e-12
            assert np.max(np.abs(d.site("end_effector").xpos[:2] - pts[-1])) < 1e-9


def test_export_mjcf_cli_writes_a_model_mujoco_loads(tmp_path, capsys):
    path = tmp_path / "arm.xml"
    assert cli.main(["export", str(short(tmp_path, "masses = [1.0, 0.8, 0.5]")), "--mjcf", str(path)]) == 0
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.njnt == 3 and m.nu == 3 and np.allclose(m.body_mass[2:], [1.0, 0.8, 0.5])
    assert m.opt.timestep == pytest.approx(5e-4) and m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert capsys.readouterr().out == f"wrote {path}\n"


def test_mjcf_masses_inertia_markers_and_servos(paper):
    sc = paper.replace(obstacles=(armnav.Obstacle((15.0, 12.0), 1.0),))
    spec = PhysicsSpec(masses=[3.0, 2.0, 2.0, 1.0, 1.0, 0.5], torque_limit=40.0, servo_gain=7.0, damping=0.1)
    m = _model(sc, spec)
    assert np.allclose(m.body_mass[2:], spec.masses)
    assert {m.site(i).name for i in range(m.nsite)} == {"end_effector", "target", "obstacle_1",
                                                         *(f"landmark_{i}" for i in range(1, 5))}
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)   # nothing collides
    assert np.allclose(m.actuator_forcerange, [[-40.0, 40.0]] * 6) and np.all(m.actuator_forcelimited)
    assert np.allclose(m.actuator_gainprm[:, 0], 7.0) and np.allclose(m.actuator_biasprm[:, 2], -7.0)
    assert np.allclose(m.dof_damping, 0.1)
    # the capsule formula against MuJoCo's own inertia of a capsule geom of the same density
    r, length, rho = 0.1, 1.3, 700.0
    probe = mujoco.MjModel.from_xml_string(
        f'<mujoco><worldbody><body><freejoint/><geom type="capsule" fromto="0 0 0 {length} 0 0" size="{r}" '
        f'density="{rho}"/></body></worldbody></mujoco>')
    mass = probe.body_mass[1]
    assert mass == pytest.approx(rho * (math.pi * r * r * length + 4 / 3 * math.pi * r ** 3), rel=1e-12)
    assert np.allclose(np.sort(capsule(np.array([mass]), np.array([length]), np.array([r]))[0]),
                       np.sort(probe.body_inertia[1]), rtol=1e-9)


def test_default_servo_and_torque_limit_from_the_stretched_arm(paper):
    """The defaults rest on the stretched arm's mass matrix: MuJoCo's, at phi = 0."""
    sc = paper.replace(control=armnav.Control(xi=0.001, gain=0.05, tau=1e-5, max_joint_speed=1.0))
    phys = resolve(PhysicsSpec(), sc)
    m = _model(sc)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)   # qpos = 0: stretched along x
    full = np.zeros((6, 6))
    try:
        mujoco.mj_fullM(m, d, full)          # mujoco >= 3.5
    except TypeError:
        mujoco.mj_fullM(m, full, d.qM)
    assert np.allclose(phys.stretched_inertia, np.diag(full), rtol=1e-12)
    assert np.allclose(phys.servo_gain, np.sum(np.abs(full), axis=1) / 0.01, rtol=1e-12)
    assert np.allclose(phys.torque_limit, 2 * phys.servo_gain * 1.0, rtol=1e-12)


@pytest.mark.slow
def test_physics_run_reaches_and_writes_outputs(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["physics", str(short(tmp_path)), "--out", str(out), "--no-progress", "--animate", "--fps", "2",
                     "--duration", "1"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "reached" and s["kinematic"]["status"] == "reached"
    assert len(s["switch_times"]) == 1 and abs(s["switch_times"][0] - s["kinematic"]["switch_times"][0]) < 0.05
    assert s["path_distance"] < 0.02 * s["arm_length"]
    assert len(s["max_torque"]) == len(s["torque_limit"]) == 3
    assert all(0 < m <= lim * (1 + 1e-12) for m, lim in zip(s["max_torque"], s["torque_limit"]))
    assert 0 < s["max_torque_fraction"] <= 1 and s["max_speed_error"] > 0
    assert 0.9 < s["max_command"] <= 1.0 + 1e-12     # the commands keep the 1 rad/s limit
    assert s["domain_kept"] and 0 < s["min_margin"] < 1
    assert s["time_to_target"] == pytest.approx(s["kinematic"]["time_to_target"], abs=0.1)
    rows = list(csv.reader((out / "trajectory.csv").open()))
    assert rows[0] == ["t", "mode", "x", "y", "phi_1", "phi_2", "phi_3"]
    assert float(rows[-1][0]) == pytest.approx(3.0) and rows[-1][1] == "2"
    assert (out / "animation.gif").read_bytes()[:6] == b"GIF89a"
    for name in ("workspace.png", "angles.png", "tracking.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "path distance:" in capsys.readouterr().out
    assert mujoco.MjModel.from_xml_path(str(out / "arm.xml")).nu == 3


@pytest.mark.parametrize("physics, statuses", [
    ("torque_limit = 1e-5", {"timeout", "stalled"}),                      # cannot move it in time
    ("torque_limit = 0.05\ngravity = [0.0, -9.81, 0.0]", {"failed", "stalled"}),   # cannot hold it up
])
def test_too_weak_motors_are_never_a_success(tmp_path, physics, statuses):
    out = tmp_path / "out"
    assert cli.main(["physics", str(short(tmp_path, physics)), "--out", str(out), "--no-plots",
                     "--no-progress"]) == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] in statuses, s["message"]
    assert "reached" not in s["status"]


@pytest.mark.parametrize("physics, message", [
    ("density = -1.0", "`physics.density` must be > 0, got -1.0"),
    ("density = 10.0\nmasses = 1.0", "`physics.density` and `physics.masses` exclude each other"),
    ("masses = [1.0, 2.0]", "`physics.masses` must have 3 entries for a 3-link arm, got 2: [1.0, 2.0]"),
    ("torque_limit = [1.0, 0.0, 1.0]", "`physics.torque_limit[1]` must be > 0, got 0.0"),
    ("damping = -0.1", "`physics.damping` must be >= 0, got -0.1"),
    ("servo_gain = \"high\"", "`physics.servo_gain` must be a finite number, got 'high'"),
    ("control_rate = 0", "`physics.control_rate` must be > 0 (Hz), got 0.0"),
    ("gravity = [0.0, 1.0]", "`physics.gravity` must be a list of 3 numbers (m/s^2), got [0.0, 1.0]"),
    ("timestep = inf", "`physics.timestep` must be a finite number, got inf"),
    ("mass = 1.0", "unknown key `physics.mass`"),
    ("density = 1e-12", "`physics.density` gives link 1 a mass of 1.61e-16 kg"),
    ("masses = 1e308", "`physics.masses` makes the arm's moments of inertia non-finite"),
    ("gravity = [1.7e308, -1.7e308, 0.0]", "`physics.gravity` makes the arm's torque limits non-finite"),
])
def test_invalid_physics_is_one_line_exit_2_nothing_written(tmp_path, capsys, physics, message):
    out = tmp_path / "out"
    p = short(tmp_path, physics)
    for argv in (["physics", str(p), "--out", str(out)], ["export", str(p), "--mjcf", str(out / "arm.xml")]):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("armnav: error: " + message) and err.count("\n") == 1, err
        assert not out.exists()
    with pytest.raises(armnav.ScenarioError) as exc:   # one loader, one verdict: `armnav run` refuses it too
        armnav.load_scenario(p)
    assert str(exc.value).startswith(message)


def test_bad_rate_and_missing_mujoco(tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    assert cli.main(["physics", str(short(tmp_path)), "--rate", "-5", "--out", str(out)]) == 2
    assert capsys.readouterr().err == "armnav: error: `--rate` must be a finite number > 0 (Hz), got -5.0\n"
    for physics, message in (("control_rate = 0.1", "`physics.control_rate` = 0.1 Hz gives no control step"),
                             ("timestep = 1e-9", "`physics.timestep` = 1e-09 s makes 3e+09 physics steps")):
        assert cli.main(["physics", str(short(tmp_path, physics)), "--out", str(out)]) == 2
        assert capsys.readouterr().err.startswith("armnav: error: " + message)
    monkeypatch.setitem(sys.modules, "mujoco", None)   # import mujoco now raises ImportError
    assert cli.main(["physics", str(short(tmp_path)), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    from armnav.support.extras import install_hint
    assert install_hint("physics") in err and "[physics]" in err and err.count("\n") == 1
    assert not out.exists()
    assert cli.main(["export", str(short(tmp_path)), "--mjcf", str(tmp_path / "arm.xml")]) == 0  # no mujoco needed
    with pytest.raises(ScenarioError):
        PhysicsSpec(control_rate=True)


def test_a_diverging_physics_state_is_a_failed_run_not_a_crash(tmp_path, capfd):
    # finite inputs whose MuJoCo state overflows (NaN joint angles): `failed`, strict JSON, exit 1
    out = tmp_path / "out"
    p = short(tmp_path, "gravity = [0.0, -1e200, 0.0]")
    assert cli.main(["physics", str(p), "--out", str(out), "--no-plots", "--no-progress", "--t-final", "0.05"]) == 1
    s = json.loads((out / "summary.json").read_text(), parse_constant=lambda c: pytest.fail(c))
    assert s["status"] == "failed" and "diverged" in s["message"], s["message"]
    out_, err = capfd.readouterr()
    assert "Traceback" not in err and "WARNING" not in out_ + err   # MuJoCo's own warning is the run's message
    # MuJoCo's reset on an unstable step (qpos back to 0) is not blamed on the controller leaving D
    from armnav.physics.loop import run_physics
    n = 50   # the default servos of a 50-link arm are too stiff for the default 0.5 ms step
    text = (f"[arm]\nbase = [0.0, 0.0]\nlengths = {[1.0] * n}\ninitial_angles = {[1.2] + [0.1] * (n - 1)}\n"
            "link1_limit = 0.3\njoint_max = 2.6\n[target]\ncenter = [15.0, 25.0]\nradius = 0.2\neta = 0.5\n"
            "[control]\nxi = 0.01\ngain = 1.0\ntau = 1e-4\n[simulation]\nt_final = 5.0\n")
    sc = armnav.load_scenario(short(tmp_path, text=text))
    run = run_physics(sc, t_final=0.01)
    assert run.status == "failed" and "diverged" in run.message, run.message


def test_obstacles_are_checked_on_the_physical_arm(tmp_path):
    from armnav.physics.loop import run_physics
    sc = armnav.load_scenario(short(tmp_path)).replace(obstacles=(armnav.Obstacle((-0.5, 0.5), 0.1),))
    run = run_physics(sc, t_final=0.3)
    f = run.facts
    assert f["clearance_kept"] and 0 < f["min_clearance"] < 1.0
    # the kinematic run's, also against o(t), within the physical arm's lag (against the t = 0 centres: 0.29)
    assert f["min_clearance"] == pytest.approx(run.kinematic.min_clearance, abs=0.03)
    # a measured pose with a link inside the obstacle is outside D: zero command, never a success
    from armnav.run.controller import Controller
    ctl = Controller(sc)
    base = np.array(sc.arm.base)
    heading = math.atan2(0.5 - base[1], -0.5 - base[0])   # link 1 straight at the obstacle's centre
    phi = np.array([heading, 0.0, 0.0])
    assert np.all(ctl.command(phi) == 0) and ctl.status == "outside"


def test_paper_example_with_speed_limit_visits_every_landmark(paper):
    """The issue's target, over the part of the run where the switches happen (to t = 4; the
    whole run to t = 500 is measured in the README: reached, path within 0.155)."""
    from armnav.physics.loop import run_physics
    sc = paper.replace(control=armnav.Control(xi=0.001, gain=0.05, tau=1e-5, max_joint_speed=1.0))
    run = run_physics(sc, t_final=4.0)
    f = run.facts
    assert len(run.switch_times) == 4 and run.mode[-1] == 5
    assert np.max(np.abs(np.array(run.switch_times) - run.kinematic.switch_times)) < 0.1
    assert f["path_distance_physical_to_kinematic"] < 0.02 * 25.2
    assert f["max_torque_demand_fraction"] <= 1.0 and f["saturated_fraction"] == 0.0
    assert f["max_command"] <= 1.0 + 1e-12


def test_example_file_spells_out_the_defaults():
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "examples" / "physics.toml"
    sc = armnav.load_scenario(path)
    # the same scenario (the [physics] table aside, which it keeps)
    assert sc.replace(tables={}) == armnav.load_scenario(path.with_name("speed_limit.toml"))
    assert sc.tables["physics"]["density"] == 1000.0
    mine, default = resolve(PhysicsSpec.from_file(path), sc), resolve(PhysicsSpec(), sc)
    for name in ("mass", "radius", "inertia", "servo_gain", "torque_limit", "damping"):
        assert np.allclose(getattr(mine, name), getattr(default, name), rtol=1e-12)


MIXED = SHORT.replace("""lengths = [0.5, 0.4, 0.3]
initial_angles = [1.2, -0.6, 0.9]""", """lengths = [0.5, 0.4, 0.3, 0.2]
initial_angles = [1.2, -0.6, 0.9, 0.7]
joint_types = ["prismatic", "revolute", "prismatic", "prismatic"]
length_limits = [[0.3, 0.8], [0.1, 0.5], [0.15, 0.25]]""")


def test_mjcf_of_a_mixed_arm_telescopes_as_the_chain(tmp_path):
    """Slide joints (MATH.md section 10): MuJoCo's joint frames and end-effector site at random
    states (lengths inside their limits) are the chain's positions."""
    sc = armnav.load_scenario(short(tmp_path, text=MIXED))
    m = _model(sc)
    d = mujoco.MjData(m)
    arm = sc.arm
    assert [m.joint(i).name for i in range(m.njnt)] == [f"joint_{i}" for i in range(1, 5)]
    slide, hinge = mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE
    assert list(m.jnt_type) == [slide, hinge, slide, slide]
    lims = armnav.present.export.joint_limits(arm)
    assert np.array_equal(m.jnt_range, lims) and np.array_equal(m.jnt_range[[0, 2, 3]], arm.length_limits)
    assert np.array_equal(m.qpos0[[0, 2, 3]], [0.5, 0.3, 0.2])   # ref: the model's pose is the scenario's
    chain = arm.chain
    rng = np.random.default_rng(5)
    for q in [np.array(arm.initial_state)] + [np.array([rng.uniform(lo, hi) for lo, hi in lims]) for _ in range(30)]:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pts = chain.positions(q)
        # where each joint sits: a hinge's body, a slide's sleeve (welded to the parent)
        joints = np.array([d.body(f"sleeve_{i}" if i != 2 else "link_2").xpos for i in range(1, 5)])
        assert np.max(np.abs(joints[:, :2] - pts[:-1])) < 1e-9 and np.max(np.abs(joints[:, 2])) < 1e-12
        assert np.max(np.abs(d.joint("joint_2").xanchor[:2] - pts[1])) < 1e-9
        # a sliding body sits at its link's end: P_i
        ends = np.array([d.body(f"link_{i}").xpos for i in (1, 3, 4)])
        assert np.max(np.abs(ends[:, :2] - pts[[1, 3, 4]])) < 1e-9
        assert np.max(np.abs(d.site("end_effector").xpos[:2] - pts[-1])) < 1e-9
        # the default servos rest on a bound of the mass matrix over every pose
        mujoco.mj_forward(m, d)
        full = np.zeros((4, 4))
        try:
            mujoco.mj_fullM(m, d, full)
        except TypeError:
            mujoco.mj_fullM(m, full, d.qM)
        phys = resolve(PhysicsSpec(), sc)
        assert np.all(np.sum(np.abs(full), axis=1) <= phys.servo_gain * 0.01 * (1 + 1e-12))
    # the telescope's parts: MuJoCo's masses are the link masses, split; slide servos; force limits
    phys = resolve(PhysicsSpec(masses=[1.0, 0.8, 0.5, 0.2]), sc)
    m = _model(sc, PhysicsSpec(masses=[1.0, 0.8, 0.5, 0.2]))
    per_link = [m.body_mass[m.body(f"link_{i}").id] + (m.body_mass[m.body(f"sleeve_{i}").id] if i != 2 else 0)
                for i in range(1, 5)]
    assert np.allclose(per_link, [1.0, 0.8, 0.5, 0.2], rtol=1e-12)
    assert np.all(phys.sleeve_mass[[0, 2, 3]] > 0) and phys.sleeve_mass[1] == 0
    assert m.nu == 4 and list(m.actuator_trnid[:, 0]) == [0, 1, 2, 3]
    assert np.allclose(m.actuator_forcerange[:, 1], phys.torque_limit)
    # rated speeds: the revolute joint's 1 rad/s, the prismatic joints' stroke per second (none set)
    stroke = np.array([0.5, 0.4, 0.1])
    assert np.allclose(phys.torque_limit[[0, 2, 3]], 2 * phys.servo_gain[[0, 2, 3]] * stroke.max())
    assert np.isclose(phys.torque_limit[1], 2 * phys.servo_gain[1] * 1.0)


def test_mjcf_velocity_limit_on_slide_joints(tmp_path):
    sc = armnav.load_scenario(short(tmp_path, text=MIXED))
    sc = sc.replace(control=__import__("dataclasses").replace(sc.control, max_length_speed=0.2))
    m = mujoco.MjModel.from_xml_string(mjcf(sc, velocity=2.0))
    assert np.allclose(m.actuator_ctrlrange, [[-0.2, 0.2], [-2.0, 2.0], [-0.2, 0.2], [-0.2, 0.2]])


@pytest.mark.slow
def test_paper_example_timed_limit_runs_the_arm_at_its_rated_speed(paper):
    """Timing "limit" (MATH.md section 8) on the physical arm: the Controller commands the fastest
    joint at max_joint_speed all the way (the kinematic run reaches at t ~ 2.74), the servos follow
    and the switches happen where the kinematic run's do."""
    from armnav.physics.loop import run_physics
    sc = paper.replace(control=armnav.Control(xi=0.001, gain=0.05, tau=1e-5, max_joint_speed=1.0, timing="limit"))
    run = run_physics(sc, t_final=3.5)
    f = run.facts
    assert run.kinematic.timing == "limit" and run.kinematic.time_to_target < 3.0
    assert len(run.switch_times) == 4 and run.mode[-1] == 5
    assert np.max(np.abs(np.array(run.switch_times) - run.kinematic.switch_times)) < 0.1
    assert f["path_distance_physical_to_kinematic"] < 0.02 * 25.2
    assert f["max_command"] <= 1.0 + 1e-12 and f["max_command"] >= 1.0 - 1e-9


@pytest.mark.slow
def test_physics_loop_on_a_mixed_arm_follows_the_kinematic_run(tmp_path):
    """The closed loop with slide joints: the Controller's commands drive MuJoCo's telescopes,
    the physical path stays on the kinematic one, the lengths inside their limits."""
    from armnav.physics.loop import run_physics
    sc = armnav.load_scenario(short(tmp_path, text=MIXED))
    run = run_physics(sc, t_final=2.0)
    assert run.status != "failed" and run.facts["domain_kept"]
    assert run.facts["path_distance"] < 0.01 * run.facts["arm_length"]   # measured: 0.17% at t = 3
    lengths = run.angles[:, [0, 2, 3]]
    lo, hi = np.array(sc.arm.length_limits).T
    assert np.all((lengths > lo) & (lengths < hi)) and np.ptp(lengths[:, 0]) > 0.05   # joint 1 telescopes
    np.testing.assert_allclose(run.angles[-1], run.kinematic.at([run.t[-1]])[0], atol=1e-2)
    np.testing.assert_allclose(run.end_effector, sc.arm.chain.positions(run.angles)[:, -1], atol=1e-12)
    s = run.summary()
    assert list(s["final_state"]) == ["l_1", "phi_2", "l_3", "l_4"] and s["joint_types"][0] == "prismatic"
    assert run.to_csv().splitlines()[0] == "t,mode,x,y,l_1,phi_2,l_3,l_4"
    assert "rad/s or m/s at most" in run.report()
    assert [p.name for p in run.save_figures(tmp_path)] == ["workspace.png", "angles.png", "tracking.png"]


def test_mjcf_telescope_geometry_and_the_worst_margin_of_a_mixed_arm(tmp_path):
    """The drawn telescope: the sleeve from the joint to l_min, the rod ending at the link's end
    (the next joint) l_max - l_min long, at every length; a state past a length limit is named."""
    sc = armnav.load_scenario(short(tmp_path, text=MIXED))
    m = _model(sc)
    d = mujoco.MjData(m)
    chain = sc.arm.chain
    rng = np.random.default_rng(2)
    lims = armnav.present.export.joint_limits(sc.arm)
    for _ in range(10):
        q = np.array([rng.uniform(lo, hi) for lo, hi in lims])
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pts = chain.positions(q)
        for k, (lo, hi) in zip(sc.arm.prismatic, sc.arm.length_limits):
            u = (pts[k + 1] - pts[k]) / q[k]
            sleeve, rod = m.geom(f"sleeve_{k + 1}"), m.geom(f"link_{k + 1}")
            assert np.allclose(d.geom(sleeve.id).xpos[:2], pts[k] + lo / 2 * u, atol=1e-9)
            assert np.allclose(d.geom(rod.id).xpos[:2], pts[k + 1] - (hi - lo) / 2 * u, atol=1e-9)
            assert rod.size[1] == pytest.approx((hi - lo) / 2) and sleeve.size[1] == pytest.approx(lo / 2)
            assert rod.size[0] < sleeve.size[0]                  # the rod slides inside the sleeve
    from armnav.run.model import Model
    from armnav.physics.loop import _worst_joint
    q = np.array(sc.arm.initial_state)
    q[2] = 0.5 + 1e-3                                            # l_3 past its l_max = 0.5
    assert _worst_joint(Model.from_scenario(sc), q).startswith("joint 3: ")


def test_moving_obstacle_moves_in_the_mujoco_model_and_the_clearance_sees_it(tmp_path, monkeypatch):
    """A moving obstacle is a mocap body, placed at o(t) before each control interval's physics
    steps (recorded here from inside mj_step, against o(t) written out by hand), and the
    physical arm's clearance is measured against o(t), not against where it was at t = 0."""
    from armnav.core.kinematics import joint_positions
    from armnav.physics.loop import run_physics
    moving = (armnav.Obstacle((-0.3, 0.3), 0.05, velocity=(1.0, 0.0)),
              armnav.Obstacle(None, 0.05, path=((0.0, 1.2, 0.9), (0.15, 1.0, 0.75), (0.3, 1.0, 0.7))))
    sc = armnav.load_scenario(short(tmp_path)).replace(obstacles=(armnav.Obstacle((1.6, -0.4), 0.05),) + moving)

    def by_hand(t):
        p = np.array(moving[1].path)
        return np.array([[1.6, -0.4], [-0.3 + t, 0.3], [np.interp(t, p[:, 0], p[:, 1]), np.interp(t, p[:, 0], p[:, 2])]])

    m = _model(sc)
    assert m.nmocap == 2 and m.body("obstacle_2").mocapid[0] == 0 and m.body("obstacle_3").mocapid[0] == 1
    assert "obstacle_1" not in {m.body(i).name for i in range(m.nbody)}      # a fixed one stays a site
    np.testing.assert_allclose(m.site("obstacle_1").pos[:2], [1.6, -0.4])
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.site("obstacle_2").xpos[:2], [-0.3, 0.3])   # at t = 0 as exported
    seen = []
    step = mujoco.mj_step

    def recording(model, data):
        time_, mocap = data.time, data.mocap_pos[:, :2].copy()
        step(model, data)   # its kinematics place the drawn site from the mocap body's position
        seen.append((time_, mocap, data.site("obstacle_3").xpos[:2].copy()))
    monkeypatch.setattr(mujoco, "mj_step", recording)
    run = run_physics(sc, t_final=0.3)
    period = 1.0 / run.spec.control_rate
    assert len(seen) == 300 * run.spec.substeps()
    for time_, mocap, site in seen:
        o = by_hand(np.floor(time_ / period + 1e-6) * period)
        np.testing.assert_allclose(mocap, o[1:], rtol=0, atol=1e-12)
        np.testing.assert_allclose(site, o[2], rtol=0, atol=1e-12)   # the drawn site follows its body
    assert seen[-1][1][0, 0] > -0.3 + 0.29                                   # it did move (0.3 in x)
    # the clearance: against o(t) at the kept samples, not the t = 0 centres
    pts = joint_positions(np.array(sc.arm.base), np.array(sc.arm.lengths), run.angles)
    a, b = pts[:, :-1], pts[:, 1:]

    def clearance(centres):
        u = b[:, :, None] - a[:, :, None]
        w = centres[:, None] - a[:, :, None]
        s = np.clip(np.sum(w * u, -1) / np.sum(u * u, -1), 0, 1)
        return np.min(np.linalg.norm(a[:, :, None] + s[..., None] * u - centres[:, None], axis=-1) - 0.05)
    now = clearance(np.stack([by_hand(t) for t in run.t]))
    then = clearance(np.broadcast_to(by_hand(0.0), (len(run.t), 3, 2)))
    f = run.facts
    assert f["clearance_kept"] and f["min_clearance"] <= now < f["min_clearance"] + 1.0 * 0.01
    assert then - now > 0.1
    # the kinematic run's, also against o(t), within the physical arm's lag (against the t = 0 centres: 0.29)
    assert f["min_clearance"] == pytest.approx(run.kinematic.min_clearance, abs=0.03)
