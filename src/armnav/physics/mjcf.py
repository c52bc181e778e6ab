"""The arm as an MJCF model (MuJoCo's XML), built like the URDF of :mod:`armnav.present.export`.

A chain in the x-y plane: ``base_link`` at (base_x, base_y, 0), hinge joints
``joint_1..joint_n`` about z, joint i+1 at (l_i, 0, 0) in link i's frame, a site
``end_effector`` at (l_n, 0, 0) in link n's: MuJoCo's angles are the paper's relative
angles (eq. 1) and its forward kinematics is :func:`armnav.core.kinematics.joint_positions`.
Joint ranges are the URDF's (the zeros of the joint-limit margins, MATH.md section 3).

A prismatic joint (MATH.md section 10) is a ``slide`` joint along x of a body
``sleeve_i`` welded to the parent at the joint's fixed relative angle; its position (qpos)
is the link's length l_i, its range ``length_limits``' [l_min, l_max], its ``ref`` the
initial length (so the model's own pose is the scenario's). The link telescopes: the sleeve,
a capsule of length l_min from the joint, stays with the parent, and the sliding body
``link_i`` sits at the slide's position, the link's end (where the next joint or the end
effector is), carrying a thinner rod of length l_max - l_min that reaches back into the
sleeve.

Each link is a capsule with the mass and inertia of :mod:`armnav.scenario.physics_table`, written out
as an explicit ``<inertial>``. Links do not collide with each other (a real planar arm stacks
its links at different heights; the kinematic model lets them cross). Each joint has a velocity
servo ``motor_i`` (torque = servo_gain (ctrl - speed), clipped at +-torque_limit). Landmarks,
the target and disk obstacles are sites: drawn, never colliding. Polygons and walls (MATH.md
section 12) are static geoms that the links' collision capsules (radius ``link_radius``) meet
(:func:`shapes`); the workspace box is drawn by sites.

Several arms (``[[arms]]``) are one model: a base body per arm, arm a's names beginning
``arm<a>_`` (none for one arm, so a one-arm ``[[arms]]`` file writes its ``[arm]`` file's text).
A moving obstacle (MATH.md section 11)
is the site ``obstacle_k`` of a mocap body of the same name, placed at its centre at t = 0: the
physics loop moves it to o(t) every control step (:func:`mocap_centers`).
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ..present.export import _f, _name, joint_limits, rectangle
from ..support.errors import ScenarioError
from ..support.files import write_text
from ..scenario.physics_table import PhysicsSpec, resolve

INTEGRATOR = "implicitfast"   # velocity servos' damping integrated implicitly: stable at any gain


def mjcf(scenario, spec: PhysicsSpec | None = None, *, name: str = "armnav_arm", velocity=None) -> str:
    """The MJCF text of ``scenario``'s arm with the physics of ``spec`` (defaults if None); of
    several arms (``[[arms]]``), one model with a base body per arm in the world body, arm a's
    bodies, joints, sites and motors named ``arm<a>_link_i``, ``arm<a>_joint_i``,
    ``arm<a>_end_effector``, ``arm<a>_motor_i`` (its landmarks ``arm<a>_landmark_i``, its target
    ``arm<a>_target``; the obstacles are shared), the ``[physics]`` table applying to each arm.

    ``velocity`` (rad/s, one number for the revolute joints or one per joint, a prismatic
    joint's in m/s), as the URDF's joint velocity limits:
    given, each servo's commanded speed is limited to it (``ctrlrange``) and the default
    torque limits are sized for it; without it the servos take any command (the physics loop
    applies ``[control] max_joint_speed`` itself)."""
    from ..core.chain import BUILTIN_NAMES, require_types
    from ..present.export import _velocity_limits, arm_prefix, per_arm_velocity
    arms = scenario.arms
    k = len(arms)
    for sc in arms:
        require_types(sc, "the MJCF export and the MuJoCo loop", BUILTIN_NAMES)   # hinge and slide only
    spec = PhysicsSpec() if spec is None else spec
    limits = [None if v is None else _velocity_limits(sc, v) for sc, v in zip(arms, per_arm_velocity(arms, velocity))]
    phys = [resolve_arm(spec, sc, a, k, rated=lim) for a, (sc, lim) in enumerate(zip(arms, limits))]
    bx, by = arms[0].arm.base
    width = float(max(float(max(p.radius)) for p in phys))
    g = " ".join(_f(v) for v in spec.gravity)
    n_text = f"{arms[0].arm.n}-link arm" if k == 1 else f"{k} arms ({'/'.join(str(sc.arm.n) for sc in arms)} links)"
    out = ['<?xml version="1.0"?>',
           f"<!-- The planar {n_text} of an armnav scenario, for MuJoCo. Angles are relative (eq. 1 of",
           "     the paper); joint ranges are the joint-limit margins' zeros. SI units. -->",
           f"<mujoco model={quoteattr(_name(name))}>",
           '  <compiler angle="radian" autolimits="true"/>',
           f'  <option timestep="{_f(spec.physics_timestep())}" gravity="{g}" integrator="{INTEGRATOR}"/>',
           '  <visual><global offwidth="1280" offheight="960"/></visual>',
           "  <worldbody>",
           f'    <light pos="{_f(bx)} {_f(by)} {_f(10 * max(sum(p.lengths) for p in phys))}" dir="0 0 -1" '
           'directional="true"/>']
    for a, sc in enumerate(arms):
        pre = arm_prefix(a, k)
        for i, lm in enumerate(sc.landmarks, start=1):
            out.append(_marker(f"{pre}landmark_{i}", lm.center, lm.radius, width, "0.2 0.4 0.9 0.35"))
        out.append(_marker(f"{pre}target", sc.target.center, sc.target.radius, width, "0.9 0.2 0.2 0.35"))
    for j, ob in enumerate(getattr(arms[0], "obstacles", ()), start=1):   # shared by every arm
        if ob.moving:   # a mocap body carries it: its position is set, not simulated
            out += [f'    <body name="obstacle_{j}" mocap="true" pos="{_f(ob.center[0])} {_f(ob.center[1])} 0">',
                    "  " + _marker(f"obstacle_{j}", (0.0, 0.0), ob.radius, width, "0.3 0.3 0.3 0.6"), "    </body>"]
        else:
            out.append(_marker(f"obstacle_{j}", ob.center, ob.radius, width, "0.3 0.3 0.3 0.6"))
    static, assets = shapes(arms[0], width)   # polygons, walls, the workspace box: shared by every arm
    out += static
    collide = bool(arms[0].polygons or arms[0].walls)
    for a, (sc, p) in enumerate(zip(arms, phys)):
        out += _arm_bodies(sc.arm, p, arm_prefix(a, k), width, collide)
    if assets:   # a convex polygon's prism (MuJoCo takes a mesh's convex hull: exact for it)
        at = out.index("  <worldbody>")
        out[at:at] = ["  <asset>", *assets, "  </asset>"]
    out += ["  </worldbody>", "  <actuator>"]
    for a, (sc, p, lim) in enumerate(zip(arms, phys, limits)):
        pre = arm_prefix(a, k)
        for i in range(1, sc.arm.n + 1):
            t = float(p.torque_limit[i - 1])
            speed = "" if lim is None else f' ctrlrange="{_f(-lim[i - 1])} {_f(lim[i - 1])}"'
            out.append(f'    <velocity name="{pre}motor_{i}" joint="{pre}joint_{i}" kv="{_f(p.servo_gain[i - 1])}" '
                       f'forcerange="{_f(-t)} {_f(t)}"{speed}/>')
    out += ["  </actuator>", "</mujoco>", ""]
    return "\n".join(out)


def resolve_arm(spec: PhysicsSpec, sc, a: int, k: int, rated=None):
    """:func:`~armnav.scenario.physics_table.resolve` for arm a of k (0-based): its message names
    the arm when there are several (a per-link list of ``[physics]`` applies to every arm)."""
    if k == 1:
        return resolve(spec, sc, rated=rated)
    try:
        return resolve(spec, sc, rated=rated)
    except ScenarioError as exc:
        raise ScenarioError(f"{exc} (arms[{a}]: a [physics] list applies to every arm)") from None


def _arm_bodies(arm, phys, pre: str, width: float, collide: bool = False) -> list[str]:
    """One arm's bodies, from its base body in the world body to its end-effector site, every
    name beginning ``pre``; with ``collide`` (a scenario with polygons or walls) each link also
    carries its collision capsule (:func:`_collision`)."""
    from ..joints import of_arm
    from ..present.export import joint_offsets
    n = arm.n
    bx, by = arm.base
    out = [f'    <body name="{pre}base_link" pos="{_f(bx)} {_f(by)} 0">',
           f'      <geom name="{pre}base" type="cylinder" size="{_f(2 * width)} {_f(width)}" contype="0" '
           'conaffinity="0" rgba="0.4 0.4 0.4 1"/>']
    indent = "      "
    offset = joint_offsets(arm)
    kinds = of_arm(arm)   # what MJCF calls each joint type (hinge, slide)
    opened = 0
    for i, (lo, hi) in enumerate(joint_limits(arm), start=1):
        k = i - 1
        length = float(phys.lengths[k])
        m, (ia, ic, iz) = float(phys.body_mass[k]), phys.inertia[k]
        damping = f'damping="{_f(phys.damping[k])}"'
        if phys.prismatic[k]:
            sleeve, rod = float(length - (hi - lo)), float(hi - lo)
            ref = float(arm.lengths[k])
            sa, sc, sz = phys.sleeve_inertia[k]
            out += [f'{indent}<body name="{pre}sleeve_{i}" pos="{_f(offset[k])} 0 0" '
                    f'euler="0 0 {_f(arm.initial_angles[k])}">',
                    f'{indent}  <inertial pos="{_f(sleeve / 2)} 0 0" mass="{_f(phys.sleeve_mass[k])}" '
                    f'diaginertia="{_f(sa)} {_f(sc)} {_f(sz)}"/>',
                    f'{indent}  <geom name="{pre}sleeve_{i}" type="capsule" fromto="0 0 0 {_f(sleeve)} 0 0" '
                    f'size="{_f(phys.radius[k])}" contype="0" conaffinity="0" rgba="0.55 0.6 0.7 1"/>']
            if collide:
                out.append(_collision(f"{pre}sleeve_{i}", 0.0, sleeve, arm, indent + "  "))
            indent += "  "
            out += [f'{indent}<body name="{pre}link_{i}" pos="{_f(ref)} 0 0">',
                    f'{indent}  <joint name="{pre}joint_{i}" type="{kinds[k].mjcf}" axis="1 0 0" '
                    f'range="{_f(lo)} {_f(hi)}" ref="{_f(ref)}" {damping}/>',
                    f'{indent}  <inertial pos="{_f(-rod / 2)} 0 0" mass="{_f(m)}" '
                    f'diaginertia="{_f(ia)} {_f(ic)} {_f(iz)}"/>',
                    f'{indent}  <geom name="{pre}link_{i}" type="capsule" fromto="{_f(-rod)} 0 0 0 0 0" '
                    f'size="{_f(phys.rod_radius[k])}" contype="0" conaffinity="0" rgba="0.2 0.4 0.8 1"/>']
            if collide:
                out.append(_collision(f"{pre}link_{i}", -rod, 0.0, arm, indent + "  "))
            opened += 2
        else:
            out += [f'{indent}<body name="{pre}link_{i}" pos="{_f(offset[k])} 0 0">',
                    f'{indent}  <joint name="{pre}joint_{i}" type="{kinds[k].mjcf}" axis="0 0 1" '
                    f'range="{_f(lo)} {_f(hi)}" {damping}/>',
                    f'{indent}  <inertial pos="{_f(length / 2)} 0 0" mass="{_f(m)}" '
                    f'diaginertia="{_f(ia)} {_f(ic)} {_f(iz)}"/>',
                    f'{indent}  <geom name="{pre}link_{i}" type="capsule" fromto="0 0 0 {_f(length)} 0 0" '
                    f'size="{_f(phys.radius[k])}" contype="0" conaffinity="0" rgba="0.2 0.4 0.8 1"/>']
            if collide:
                out.append(_collision(f"{pre}link_{i}", 0.0, length, arm, indent + "  "))
            opened += 1
        indent += "  "
    out.append(f'{indent}<site name="{pre}end_effector" pos="{_f(offset[n])} 0 0" size="{_f(width)}"/>')
    for _ in range(opened):
        indent = indent[:-2]
        out.append(f"{indent}</body>")
    out.append("    </body>")
    return out


# contact bits: a link's collision capsule (LINK) meets the static shapes (STATIC) only, never
# another link (the kinematic model lets an arm's links cross unless self_collision, whose barrier
# keeps them apart; :mod:`.loop` checks it on the physical arm)
LINK, STATIC = 2, 1
THIN = 1e-6   # a segment's capsule radius (a wall's, a link's of link_radius 0), of the arm's length


def _collision(name, x0, x1, arm, indent) -> str:
    """A link's collision capsule ``<name>_collision`` from x0 to x1 on its body's x-axis: radius
    ``arm.link_radius`` (a segment's, :data:`THIN` of the arm's length, when it is 0); invisible."""
    r = max(float(arm.link_radius), THIN * float(sum(arm.max_lengths())))
    return (f'{indent}<geom name="{name}_collision" type="capsule" fromto="{_f(x0)} 0 0 {_f(x1)} 0 0" '
            f'size="{_f(r)}" contype="{LINK}" conaffinity="{STATIC}" group="3" rgba="0 0 0 0"/>')


def shapes(scenario, width: float) -> tuple[list[str], list[str]]:
    """The static shapes of MATH.md section 12 as world-body geoms, and the mesh assets they use:
    a convex polygon ``polygon_k`` is a ``box`` when it is a rectangle, else a ``mesh`` prism
    (its vertices at z = +-height/2; MuJoCo collides a mesh's convex hull, the polygon itself);
    a wall ``wall_k`` a capsule of radius THIN x its length between its ends; both collide with
    the links' capsules. The workspace box is four non-colliding sites ``workspace_*`` along its
    sides (joints are kept inside it by the barrier, a link's capsule may reach past a side)."""
    h = 2 * width   # half-height of a prism: taller than the links
    out, assets = [], []
    grey = 'rgba="0.45 0.35 0.3 0.8"'
    bits = f'contype="{STATIC}" conaffinity="{LINK}"'
    for k, poly in enumerate(scenario.polygons, start=1):
        rect = rectangle(poly.vertices)
        if rect is not None:
            (cx, cy), (a, b), yaw = rect
            out.append(f'    <geom name="polygon_{k}" type="box" pos="{_f(cx)} {_f(cy)} 0" euler="0 0 {_f(yaw)}" '
                       f'size="{_f(a)} {_f(b)} {_f(h)}" {bits} {grey}/>')
        else:   # the vertices about their mean, the geom there: doubles where MuJoCo keeps floats
            v = np.asarray(poly.vertices, float)
            c = v.mean(axis=0)
            pts = " ".join(f"{_f(x - c[0])} {_f(y - c[1])} {_f(z)}" for z in (-h, h) for x, y in v)
            assets.append(f'    <mesh name="polygon_{k}" vertex="{pts}"/>')
            out.append(f'    <geom name="polygon_{k}" type="mesh" mesh="polygon_{k}" pos="{_f(c[0])} {_f(c[1])} 0" '
                       f'{bits} {grey}/>')
    for k, wall in enumerate(scenario.walls, start=1):
        (x0, y0), (x1, y1) = wall.segment
        r = THIN * float(np.hypot(x1 - x0, y1 - y0))
        out.append(f'    <geom name="wall_{k}" type="capsule" fromto="{_f(x0)} {_f(y0)} 0 {_f(x1)} {_f(y1)} 0" '
                   f'size="{_f(r)}" {bits} {grey}/>')
        # what shows it: a thin box along the segment, not colliding
        yaw = float(np.arctan2(y1 - y0, x1 - x0))
        out.append(f'    <site name="wall_{k}" type="box" pos="{_f((x0 + x1) / 2)} {_f((y0 + y1) / 2)} 0" '
                   f'euler="0 0 {_f(yaw)}" size="{_f(np.hypot(x1 - x0, y1 - y0) / 2)} {_f(width / 4)} {_f(h)}" '
                   f'{grey}/>')
    ws = scenario.workspace
    if ws is not None:
        (x0, x1), (y0, y1) = ws.bounds
        for side, (cx, cy, a, b) in (("xmin", (x0, (y0 + y1) / 2, 0, (y1 - y0) / 2)),
                                     ("xmax", (x1, (y0 + y1) / 2, 0, (y1 - y0) / 2)),
                                     ("ymin", ((x0 + x1) / 2, y0, (x1 - x0) / 2, 0)),
                                     ("ymax", ((x0 + x1) / 2, y1, (x1 - x0) / 2, 0))):
            out.append(f'    <site name="workspace_{side}" type="box" pos="{_f(cx)} {_f(cy)} 0" '
                       f'size="{_f(a + width / 8)} {_f(b + width / 8)} {_f(width / 4)}" rgba="0.3 0.3 0.3 0.4"/>')
    return out, assets


def mocap_centers(model, obstacles) -> tuple[np.ndarray, np.ndarray]:
    """Where the moving obstacles' mocap bodies are in ``model`` (a mujoco.MjModel of
    :func:`mjcf`): their rows of ``MjData.mocap_pos``, and their indices in ``obstacles``."""
    moving = np.array([k for k, ob in enumerate(obstacles) if ob.moving], int)
    rows = np.array([model.body(f"obstacle_{k + 1}").mocapid[0] for k in moving], int)
    return rows, moving


def _marker(name, center, radius, width, rgba) -> str:
    return (f'    <site name="{name}" type="cylinder" pos="{_f(center[0])} {_f(center[1])} 0" '
            f'size="{_f(radius)} {_f(width / 4)}" rgba="{rgba}"/>')


def write_mjcf(scenario, path, spec: PhysicsSpec | None = None, **kw) -> Path:
    """Write :func:`mjcf` to ``path`` atomically."""
    write_text(path, mjcf(scenario, spec, **kw))
    return Path(path)
