"""Exports for robot software: a URDF of the planar arm, and a run as a joint trajectory.

URDF: a chain in the x-y plane. A fixed joint puts ``base_link`` at (base_x, base_y, 0) in
``world``; revolute joints turn about z, joint i+1 sits at (l_i, 0, 0) in link i's frame, and
a fixed ``end_effector`` frame sits at the end of link n. So the URDF's angles are the paper's
relative angles (eq. 1) and its forward kinematics is the chain's
(:meth:`armnav.core.chain.Chain.positions`). Limits: joint 1 in (theta, pi - theta), joint i >= 2
in (-phimax_i, phimax_i) (MATH.md section 3).

A prismatic joint (MATH.md section 10) is ``type="prismatic"`` along x of a frame turned by
its fixed relative angle (the joint origin's yaw) at the end of the previous link; its
position is the link's length l_i, its limits ``length_limits``' [l_min, l_max]. Its link's
frame sits at the link's end (where the next joint is): the link is drawn as a telescope, a
sleeve of length l_min on the parent and a rod of length l_max - l_min sliding in it.

Several arms (``[[arms]]``, MATH.md section 11): one robot, a ``<prefix>base_link`` per arm
fixed on ``world`` at its base, arm a's links and joints named with the prefix ``arm<a>_``
(:func:`arm_prefix`; none for one arm), and in the trajectory every arm's joints in turn.

Trajectory: the shape of ROS's ``trajectory_msgs/JointTrajectory`` (joint names; points
with positions, velocities and ``time_from_start``), sampled at an even rate from the
run's dense output; the velocities are the controller's joint speed commands, the
right-hand side of the active mode (eq. 12) at each point. A prismatic joint's position is
its length (and in the CSV its columns say so: ``joint_i_length``, ``joint_i_length_velocity``).
"""

from __future__ import annotations

import bisect
import csv
import io
import math
import re
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..support import checks
from ..support.errors import ScenarioError
from ..support.files import write_text
from ..scenario.schema import rated_speeds, state_box

DEFAULT_VELOCITY = 2 * math.pi   # rad/s: the URDF limit when [control] max_joint_speed is not set
DEFAULT_EFFORT = 10.0            # the model has no dynamics: a placeholder loaders require
DEFAULT_RATE = 20.0              # Hz, trajectory sample rate
MAX_POINTS = 1_000_000           # trajectory points: ~70 s of sampling and ~100 bytes each per joint


def joint_names(n: int) -> list[str]:
    """The joints' names, as in the URDF and the trajectory: joint_1..joint_n."""
    return [f"joint_{i}" for i in range(1, n + 1)]


def joint_limits(arm) -> list[tuple[float, float]]:
    """(lower, upper) of each joint's state: (theta, pi - theta), then (-phimax_i, phimax_i) for
    a revolute joint; a prismatic joint's [l_min, l_max] (``arm.length_limits``)."""
    return [(float(lo), float(hi)) for lo, hi in state_box(arm)]


def _velocity_limits(scenario, velocity) -> tuple[float, ...]:
    return rated_speeds(scenario, velocity, DEFAULT_VELOCITY)


def _name(name: str) -> str:
    clean = re.sub(r"[^A-Za-z0-9_]", "_", name).strip("_")
    return clean or "armnav_arm"


def _f(x: float) -> str:
    return repr(float(x))   # shortest text that reads back as the same double


def _box_inertia(m, a, b, c):
    """Inertia of a solid box with sides a (x), b (y), c (z) about its centre."""
    return m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12


def telescope(arm) -> list[tuple[float, float]]:
    """Where each link's own body lies along its x-axis, from its frame: (start, length).
    A revolute link's frame is its joint (0, l_i); a prismatic link's frame is the link's end,
    where the next joint sits, and its body is the sliding rod behind it (-(l_max - l_min),
    l_max - l_min); its sleeve, (0, l_min) from the joint, belongs to the parent
    (:func:`sleeves`)."""
    out = [(0.0, float(v)) for v in arm.lengths]
    for i, (lo, hi) in zip(arm.prismatic, arm.length_limits or ()):
        out[i] = (-(hi - lo), hi - lo)
    return out


def sleeves(arm) -> dict[int, float]:
    """Joint index (0-based) -> the sleeve length l_min of each prismatic link."""
    return {i: float(lo) for i, (lo, _) in zip(arm.prismatic, arm.length_limits or ())}


def joint_offsets(arm) -> list[float]:
    """Where joint i sits on its parent's x-axis (i = 1..n, then the end effector on link n):
    0 on the base, l_{i-1} on a revolute link, 0 on a prismatic link (its frame is its end)."""
    pr = set(arm.prismatic)
    return [0.0] + [0.0 if i in pr else float(arm.lengths[i]) for i in range(arm.n)]


def _visual(x, yaw, length, width, colour):
    """A box's visual and collision: its centre ``x[1]`` along a frame turned by ``yaw`` at
    ``x[0]`` on the link's x-axis."""
    c, s = math.cos(yaw), math.sin(yaw)
    geo = f'<box size="{_f(length)} {_f(width)} {_f(width)}"/>'
    origin = f'<origin xyz="{_f(x[0] + c * x[1])} {_f(s * x[1])} 0" rpy="0 0 {_f(yaw)}"/>'
    return [f"    <visual>{origin}<geometry>{geo}</geometry>"
            f'<material name="{colour}"/></visual>',
            f"    <collision>{origin}<geometry>{geo}</geometry></collision>"]


def _capsule(x0, x1, r) -> list[str]:
    """A capsule of radius r from x0 to x1 on the link's x-axis as collisions (URDF has no capsule
    primitive): a cylinder along x and a sphere at each end."""
    cyl = (f'    <collision><origin xyz="{_f((x0 + x1) / 2)} 0 0" rpy="0 {_f(math.pi / 2)} 0"/>'
           f'<geometry><cylinder radius="{_f(r)}" length="{_f(x1 - x0)}"/></geometry></collision>')
    return [cyl] + [f'    <collision><origin xyz="{_f(x)} 0 0" rpy="0 0 0"/><geometry><sphere radius="{_f(r)}"/>'
                    f'</geometry></collision>' for x in (x0, x1)]


def _link(name, start, length, width, colour, extra=(), radius=0.0):
    """A link's body along its x-axis from ``start``: a box of ``width`` (visual, and collision
    unless ``radius`` > 0: then a capsule of that radius, ``[arm] link_radius``)."""
    ixx, iyy, izz = _box_inertia(1.0, length, width, width)
    origin = f'<origin xyz="{_f(start + length / 2)} 0 0" rpy="0 0 0"/>'
    lines = [f'  <link name="{name}">']
    box = _visual((start + length / 2, 0.0), 0.0, length, width, colour)
    lines += box if radius <= 0 else box[:1] + _capsule(start, start + length, radius)
    lines += list(extra)
    lines += [f'    <inertial>{origin}<mass value="1.0"/>'
              f'<inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/></inertial>',
              "  </link>"]
    return lines


def arm_prefix(a: int, k: int) -> str:
    """What names arm a's (0-based) joints, links and sites among k arms: ``arm<a+1>_``, none
    for one arm (so an ``[[arms]]`` file of one arm exports what its ``[arm]`` file does)."""
    return "" if k == 1 else f"arm{a + 1}_"


def per_arm_velocity(arms, velocity) -> list:
    """``velocity`` for each arm: one number (or None) for every arm, or a list of one entry per
    joint of every arm in turn, split at the arms."""
    if not isinstance(velocity, (list, tuple)) or len(arms) == 1:
        return [velocity] * len(arms)
    sizes = [sc.arm.n for sc in arms]
    if len(velocity) != sum(sizes):
        raise ScenarioError(f"`velocity` must be one number or {sum(sizes)} (every arm's joints in turn), "
                            f"got {list(velocity)!r}")
    cuts = np.cumsum([0] + sizes)
    return [list(velocity[cuts[a]:cuts[a + 1]]) for a in range(len(arms))]


def urdf(scenario, *, name: str = "armnav_arm", velocity=None, effort: float = DEFAULT_EFFORT) -> str:
    """The URDF text of ``scenario``'s arm (see the module docstring for its frames); of several
    arms (``[[arms]]``), one robot with a base link per arm on ``world``, arm a's links and
    joints named ``arm<a>_link_i``, ``arm<a>_joint_i`` (``arm<a>_base_link``, ...).

    ``velocity`` (rad/s, one number for the revolute joints or one per joint, a prismatic
    joint's in m/s) defaults to ``[control] max_joint_speed`` (and ``max_length_speed``) when
    the scenario has them, else :data:`DEFAULT_VELOCITY` (a prismatic joint: its stroke
    l_max - l_min per second). ``effort`` is a placeholder (N m, a prismatic joint's N).
    """
    from ..core.chain import BUILTIN_NAMES, require_types
    arms = scenario.arms
    for sc in arms:
        require_types(sc, "the URDF export", BUILTIN_NAMES)   # its frames are written per built-in type
    vels = [_velocity_limits(sc, v) for sc, v in zip(arms, per_arm_velocity(arms, velocity))]
    checks.positive_option("effort", effort)
    k = len(arms)
    if k == 1:
        what = f"The planar {arms[0].arm.n}-link arm of an armnav scenario."
    else:
        what = f"The {k} planar arms ({'/'.join(str(sc.arm.n) for sc in arms)} links) of an armnav scenario;"
    out = ['<?xml version="1.0"?>',
           f"<!-- {what} Angles are relative (eq. 1 of the paper);",
           "     joint limits are the joint-limit margins' zeros: the controller keeps strictly inside.",
           "     A prismatic joint's position is its link's length. -->" if k == 1 else
           "     A prismatic joint's position is its link's length. Arm a's names begin arm<a>_. -->",
           f"<robot name={quoteattr(_name(name))}>",
           '  <material name="base_grey"><color rgba="0.4 0.4 0.4 1"/></material>',
           '  <material name="link_blue"><color rgba="0.2 0.4 0.8 1"/></material>',
           '  <material name="sleeve_grey"><color rgba="0.55 0.6 0.7 1"/></material>',
           '  <link name="world"/>']
    out += urdf_shapes(arms[0], 0.05 * max(max(sc.arm.max_lengths()) for sc in arms))   # shared by every arm
    for a, (sc, vel) in enumerate(zip(arms, vels)):
        out += _urdf_arm(sc.arm, arm_prefix(a, k), vel, effort)
    out += ["</robot>", ""]
    return "\n".join(out)


def rectangle(vertices):
    """(centre, half sides, yaw) of a convex polygon that is a rectangle (4 vertices, every corner
    square to 1e-9), else None."""
    v = np.asarray(vertices, float)
    if len(v) != 4:
        return None
    e = np.roll(v, -1, axis=0) - v
    lengths = np.hypot(e[:, 0], e[:, 1])
    corners = np.abs(np.sum(e * np.roll(e, -1, axis=0), axis=1))
    if np.any(corners > 1e-9 * lengths * np.roll(lengths, -1)):
        return None
    return v.mean(axis=0), (lengths[0] / 2, lengths[1] / 2), float(np.arctan2(e[0, 1], e[0, 0]))


THIN = 1e-6   # a wall's collision thickness, of its length (a segment has none)


def urdf_shapes(scenario, width: float) -> list[str]:
    """The static shapes of MATH.md section 12 as links fixed on ``world`` (``polygon_k``,
    ``wall_k``, each with its ``..._joint``): a convex polygon that is a rectangle is one box;
    any other convex polygon its edges as thin boxes (URDF has no prism but a mesh file; a link
    outside the polygon meets it at an edge); a wall a box along the segment (the visual
    ``width``/4 thick, the collision THIN of its length). Prisms are 4 ``width`` tall."""
    out = []
    h = 4 * width

    def box(name, x, y, yaw, length, thick, visual_thick=None):
        origin = f'<origin xyz="{_f(x)} {_f(y)} 0" rpy="0 0 {_f(yaw)}"/>'
        vt = thick if visual_thick is None else visual_thick
        return [f'    <visual>{origin}<geometry><box size="{_f(length)} {_f(vt)} {_f(h)}"/></geometry>'
                '<material name="shape_brown"/></visual>',
                f'    <collision>{origin}<geometry><box size="{_f(length)} {_f(thick)} {_f(h)}"/></geometry></collision>']

    def fixed(name, body):
        return ([f'  <link name="{name}">', *body, "  </link>", f'  <joint name="{name}_joint" type="fixed">',
                 f'    <parent link="world"/><child link="{name}"/>', '    <origin xyz="0 0 0" rpy="0 0 0"/>',
                 "  </joint>"])

    if scenario.polygons or scenario.walls:
        out.append('  <material name="shape_brown"><color rgba="0.45 0.35 0.3 0.8"/></material>')
    for k, poly in enumerate(scenario.polygons, start=1):
        rect = rectangle(poly.vertices)
        if rect is not None:
            (cx, cy), (a, b), yaw = rect
            out += fixed(f"polygon_{k}", box(f"polygon_{k}", cx, cy, yaw, 2 * a, 2 * b))
            continue
        v = np.asarray(poly.vertices, float)
        body = []
        for c, e in zip(v, np.roll(v, -1, axis=0)):
            length = float(np.hypot(*(e - c)))
            body += box(f"polygon_{k}", *(c + e) / 2, float(np.arctan2(e[1] - c[1], e[0] - c[0])), length,
                        width / 4)
        out += fixed(f"polygon_{k}", body)
    for k, wall in enumerate(scenario.walls, start=1):
        c, e = (np.asarray(p, float) for p in wall.segment)
        length = float(np.hypot(*(e - c)))
        out += fixed(f"wall_{k}", box(f"wall_{k}", *(c + e) / 2, float(np.arctan2(e[1] - c[1], e[0] - c[0])),
                                      length, THIN * length, width / 4))
    return out


def _urdf_arm(arm, pre: str, vel, effort) -> list[str]:
    """One arm's links and joints, from its base link (fixed on ``world``) to its end effector,
    every name beginning ``pre``."""
    from ..joints import of_arm
    n = arm.n
    width = 0.05 * max(arm.max_lengths())
    pr = set(arm.prismatic)
    body, sleeve, offset = telescope(arm), sleeves(arm), joint_offsets(arm)
    # a prismatic link's sleeve is drawn on its parent, turned by the joint's fixed angle
    extra = {k: [] for k in range(n + 1)}
    for i, length in sleeve.items():
        extra[i] += _visual((offset[i], length / 2), float(arm.initial_angles[i]),
                            length, width, "sleeve_grey")
    bx, by = arm.base
    out = [f'  <link name="{pre}base_link">',
           f'    <visual><geometry><cylinder radius="{_f(2 * width)}" length="{_f(width)}"/></geometry>'
           '<material name="base_grey"/></visual>',
           f'    <collision><geometry><cylinder radius="{_f(2 * width)}" length="{_f(width)}"/></geometry></collision>',
           *extra[0],
           '    <inertial><mass value="1.0"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>',
           "  </link>",
           f'  <joint name="{pre}base_joint" type="fixed">',
           f'    <parent link="world"/><child link="{pre}base_link"/>',
           f'    <origin xyz="{_f(bx)} {_f(by)} 0" rpy="0 0 0"/>',
           "  </joint>"]
    kinds = of_arm(arm)
    for i, ((lo, hi), v) in enumerate(zip(joint_limits(arm), vel), start=1):
        start, length = body[i - 1]
        prismatic = i - 1 in pr
        out += _link(f"{pre}link_{i}", start, length, 0.7 * width if prismatic else width, "link_blue", extra[i],
                     float(arm.link_radius))
        parent = f"{pre}base_link" if i == 1 else f"{pre}link_{i - 1}"
        yaw = float(arm.initial_angles[i - 1]) if prismatic else 0.0
        out += [f'  <joint name="{pre}joint_{i}" type="{kinds[i - 1].urdf}">',   # what URDF calls the type
                f'    <parent link="{parent}"/><child link="{pre}link_{i}"/>',
                f'    <origin xyz="{_f(offset[i - 1])} 0 0" rpy="0 0 {_f(yaw)}"/>',
                f'    <axis xyz="{"1 0 0" if prismatic else "0 0 1"}"/>',
                f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="{_f(effort)}" velocity="{_f(v)}"/>',
                "  </joint>"]
    out += [f'  <link name="{pre}end_effector">',
            '    <inertial><mass value="0.001"/>'
            '<inertia ixx="1e-09" ixy="0" ixz="0" iyy="1e-09" iyz="0" izz="1e-09"/></inertial>',
            "  </link>",
            f'  <joint name="{pre}end_effector_joint" type="fixed">',
            f'    <parent link="{pre}link_{n}"/><child link="{pre}end_effector"/>',
            f'    <origin xyz="{_f(offset[n])} 0 0" rpy="0 0 0"/>',
            "  </joint>"]
    return out


def write_urdf(scenario, path, **kw) -> Path:
    """Write :func:`urdf` to ``path`` atomically."""
    write_text(path, urdf(scenario, **kw))
    return Path(path)


# -- trajectories ---------------------------------------------------------------------------

def check_rate(rate, name: str = "rate") -> float:
    return checks.positive_option(name, rate, " (Hz)")


def check_points(t_end: float, rate: float, name: str = "rate") -> int:
    """The number of trajectory points over [0, t_end] at ``rate``; a ScenarioError saying why
    when there would be more than :data:`MAX_POINTS` (before any work)."""
    rate = check_rate(rate, name)
    points = math.floor(t_end * rate * (1 + 1e-12)) + 1 if math.isfinite(t_end * rate) else math.inf
    if points > MAX_POINTS:
        raise ScenarioError(f"`{name}` = {rate:g} Hz over t = 0..{t_end:g} gives {points:.3g} trajectory "
                            f"points, more than the limit of {MAX_POINTS:,}: lower `{name}` or `--t-final`")
    return int(points)


def check_trajectory_path(path, name: str = "trajectory") -> Path:
    path = Path(path)
    if path.suffix.lower() != ".json":
        raise ScenarioError(f"`{name}` must name a .json file (the CSV goes beside it), got {str(path)!r}")
    return path


def _mode_at(switch_times, t: float) -> int:
    return 1 + bisect.bisect_right(switch_times, t)


def _one_or_arms(result):
    """A one-arm ``[[arms]]`` run is its arm's own record (its trajectory that arm's, byte for
    byte); a run of several arms is itself."""
    return result.arms[0] if result.n_arms == 1 else result


def sample(result, rate: float = DEFAULT_RATE, *, progress: bool = False):
    """Times k / rate over the run, and the positions and velocities there: (m,), (m, n), (m, n).

    Positions come from the dense output; velocities are the active mode's right-hand side (of
    several arms, the composite's in the arms' combination of modes at that time, every arm's
    joints in turn). ``progress`` shows a bar on a terminal (many points take a while: ~70 us each).
    """
    from ..support.progress import progress_bar
    result = _one_or_arms(result)
    rate = check_rate(rate)
    t_end = float(result.t[-1])
    m = check_points(t_end, rate)
    times = np.arange(m) / rate
    times = times[times <= t_end]
    positions = result.at(times)
    field = _velocity_field(result)
    velocities = np.empty_like(positions)
    with progress_bar(len(times), "trajectory", unit="point", enable=None if progress else False) as bar:
        for k, (t, phi) in enumerate(zip(times, positions)):
            velocities[k] = field(float(t), phi)
            if k % 1000 == 999:
                bar.update(1000)
    return times, positions, velocities


def _velocity_field(result):
    """``(t, q) -> q'``: the right-hand side the run integrated at time t, in the mode (of several
    arms: the combination of modes) it was in then."""
    records = list(result.arms)
    switches = [sorted(r.switch_times) for r in records]
    cache = {}
    if len(records) == 1:
        from ..core.closed_loop import ModeDynamics
        from ..run.model import Model
        model = Model.from_scenario(result.scenario)

        def make(modes):
            return ModeDynamics(model, modes[0]).fun
    else:
        from ..core.switching import RULES
        from ..run.arms_closed_loop import ArmsDynamics
        from ..run.arms_model import ArmsModel
        model = ArmsModel.from_scenario(result.scenario)
        starts = [p[-1] for p in model.positions(model.phi0)]   # each rule's X_0, as the driver's
        rules = [RULES[sc.control.switching](m, x0) for sc, m, x0 in zip(result.scenario.arms, model.models, starts)]

        def make(modes):
            return ArmsDynamics(model, modes, rules, 0.0).fun

    def field(t, q):
        modes = tuple(_mode_at(sw, t) for sw in switches)
        fun = cache.get(modes)
        if fun is None:
            fun = cache[modes] = make(modes)
        return fun(t, q)
    return field


def _duration(t: float) -> dict:
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _message(names, times, pos, vel) -> dict:
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
        "joint_names": names,
        "points": [{"positions": [float(v) for v in p], "velocities": [float(v) for v in w],
                    "accelerations": [], "effort": [], "time_from_start": _duration(float(t))}
                   for t, p, w in zip(times, pos, vel)],
    }


def trajectory_joint_names(result) -> list[str]:
    """The joints' names, as in the URDF and MJCF: joint_1..joint_n; of several arms, every arm's
    in turn, ``arm<a>_joint_i``."""
    records = list(result.arms)
    return [arm_prefix(a, len(records)) + j for a, r in enumerate(records) for j in joint_names(r.n_links)]


def _columns(result) -> list[str]:
    """The CSV's header: ``time_from_start``; ``joint_i_position`` (an angle) or
    ``joint_i_length`` (a prismatic joint's, MATH.md section 10) for each joint; then
    ``joint_i_velocity`` or ``joint_i_length_velocity`` (of several arms, ``arm<a>_joint_i...``)."""
    records = list(result.arms)
    kind = ["_length" if i in set(r.scenario.arm.prismatic) else "" for r in records for i in range(r.n_links)]
    names = trajectory_joint_names(result)
    return (["time_from_start"] + [f"{j}{k or '_position'}" for j, k in zip(names, kind)]
            + [f"{j}{k}_velocity" for j, k in zip(names, kind)])


def _csv(columns, times, pos, vel) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for t, p, v in zip(times, pos, vel):
        w.writerow([repr(float(t))] + [repr(float(x)) for x in p] + [repr(float(x)) for x in v])
    return buf.getvalue()


def trajectory(result, rate: float = DEFAULT_RATE) -> dict:
    """The run as a ``trajectory_msgs/JointTrajectory``-shaped dict (JSON-ready)."""
    return _message(trajectory_joint_names(result), *sample(result, rate))


def trajectory_csv(result, rate: float = DEFAULT_RATE) -> str:
    """``time_from_start``, then each joint's position (a prismatic joint's length), then each
    joint's velocity."""
    return _csv(_columns(result), *sample(result, rate))


def write_trajectory(result, path, rate: float = DEFAULT_RATE, *, progress: bool = False) -> tuple[Path, Path]:
    """``path`` (.json, JointTrajectory-shaped) and the same as CSV beside it; both atomic."""
    path = check_trajectory_path(path)
    samples = sample(result, rate, progress=progress)
    names = trajectory_joint_names(result)
    csv_path = path.with_suffix(".csv")
    from ..support.strict_json import dumps
    write_text(path, dumps(_message(names, *samples), separators=(",", ":")) + "\n")
    write_text(csv_path, _csv(_columns(result), *samples))
    return path, csv_path
