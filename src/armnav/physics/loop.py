"""The closed loop on a rigid-body arm: MuJoCo integrates the arm, the Controller drives it.

At the control rate the :class:`~armnav.run.controller.Controller` reads the joint angles and
sets each joint's velocity-servo target to its command (eq. 12, within the speed limit);
between two reads MuJoCo takes ``substeps`` physics steps, each servo giving the torque
``servo_gain (target - speed)`` clipped at the motor's limit. Nothing of the LbCS math is
repeated here: the commands are the Controller's, i.e. ``simulate``'s right-hand side.

A prismatic joint (MATH.md section 10) is a slide joint of the MJCF (:mod:`.mjcf`): its
state is its link's length, its servo a force (N) and its speed in m/s; the commands are the
Controller's for any mix of joints.

Walls and polygons (MATH.md section 12) are static geoms of the MuJoCo model that the links'
capsules (radius ``link_radius``) collide with: the summary gives each link's clearance from
them at every control step, the workspace box's margin, and MuJoCo's contacts at every physics
step (:class:`_Shapes`); a hit or a contact is never a success.

Several arms (``[[arms]]``, MATH.md section 11) run in one MuJoCo model (:mod:`.mjcf`), the
stacked joint states read and commanded by :class:`~armnav.run.arms_controller.ArmsController`
(the composite's right-hand side, each arm switching alone), each arm's servos, torques and
speed errors its own; the record is an :class:`~.arms_run.ArmsPhysicsRun` of one
:class:`PhysicsRun` per arm, with the physical arms' smallest arm-to-arm clearance.

The kinematic run of the same scenario (``simulate``) is the reference: the summary gives
the largest distance between the physical and the kinematic end-effector paths (as curves,
both ways, since their timing differs), the largest commanded-vs-actual joint speed
difference, the largest torque against the limit, and, with obstacles, the clearance of the
physical arm, each obstacle where it is at that control step (MATH.md section 11). A moving
obstacle's mocap body in the MuJoCo model is moved there too before each control interval's
physics steps, from the same o(t) (:func:`armnav.core.clearance.track`).
"""

from __future__ import annotations

import csv
import io
import math
import time as _time
from dataclasses import dataclass, field

import numpy as np

from ..support import checks
from ..run.controller import OUTSIDE, Controller
from ..support.errors import ScenarioError
from ..support.one_arm import OneArm
from ..core.clearance import distances as obstacle_distances, geometry_gaps, track as obstacle_track
from ..scenario.schema import landmark_label
from ..support.status import message as status_message
from .mjcf import mjcf, mocap_centers
from .run_files import RunFiles
from ..scenario.physics_table import PhysicsSpec, speed_unit

RECORD_RATE = 100.0     # Hz: samples kept for trajectory.csv, figures and animation
CHUNK = 2000            # control steps between vectorised bookkeeping
PATH_SPACING = 2e-4     # path-distance resolution, as a fraction of the arm's length
MAX_PHYSICS_STEPS = 5e7  # ~20-40 min of wall time for a 6-link arm
MAX_CONTROL_STEPS = 1e7  # ~2.8 hours at 1 kHz (~7 min of wall time at the speeds measured, 160 MB)


def import_mujoco():
    """The mujoco module, or a ScenarioError saying in one line how to install it."""
    try:
        import mujoco
    except ImportError:
        from ..support.extras import install_hint
        raise ScenarioError(f"armnav physics needs MuJoCo (the `physics` extra): {install_hint('physics')} "
                            f"(or: pip install mujoco)") from None
    return mujoco


@dataclass(eq=False)
class PhysicsRun(OneArm, RunFiles):
    """A closed-loop run. Arrays are the samples kept at ``RECORD_RATE`` (and the last one);
    the figures in ``summary()`` are over every control step (or every physics step for
    torques and speeds)."""

    scenario: object
    spec: PhysicsSpec
    status: str
    message: str
    t: np.ndarray
    angles: np.ndarray
    end_effector: np.ndarray
    mode: np.ndarray
    switch_times: list
    time_to_target: float | None
    kinematic: object                      # the Result of simulate on the same scenario
    facts: dict = field(default_factory=dict)
    torque: np.ndarray | None = None        # (k,) max_i |torque_i| / limit_i over each record interval
    speed_error: np.ndarray | None = None   # (k,) max_i |target_i - speed_i| over each record interval
    stall: dict | None = None

    @property
    def n_links(self) -> int:
        return self.angles.shape[1]

    @property
    def n_landmarks(self) -> int:
        return len(self.scenario.landmarks)

    @property
    def state_names(self) -> list[str]:
        """Each joint's state, in chain order: ``phi_i`` or ``l_i`` (a prismatic joint's length)."""
        from ..core.chain import BY_NAME, state_names
        return state_names([BY_NAME[t].code for t in self.scenario.arm.types])

    def joint_positions(self, i: int | None = None) -> np.ndarray:
        return self.scenario.arm.chain.positions(self.angles if i is None else self.angles[i])

    def at(self, times) -> np.ndarray:
        """Joint angles at any times within the run (linear between kept samples). (m,) -> (m, n)."""
        times = np.atleast_1d(np.asarray(times, float))
        return np.stack([np.interp(times, self.t, self.angles[:, i]) for i in range(self.n_links)], axis=1)

    def summary(self) -> dict:
        k = self.kinematic
        return {"status": self.status, "message": self.message,
                "time_to_target": self.time_to_target,
                "switch_times": [float(s) for s in self.switch_times],
                "final_time": float(self.t[-1]),
                "final_end_effector": [float(v) for v in self.end_effector[-1]],
                "final_angles": [float(v) for v in self.angles[-1]],
                "final_state": dict(zip(self.state_names, (float(v) for v in self.angles[-1]))),
                "joint_types": list(self.scenario.arm.types),
                "final_mode": int(self.mode[-1]),
                **self.facts,
                "stall": self.stall,
                "kinematic": {"status": k.status, "time_to_target": k.time_to_target,
                              "switch_times": [float(s) for s in k.switch_times]},
                "physics": self.spec.to_dict(),
                "n_links": self.n_links, "n_landmarks": self.n_landmarks,
                "switching": self.scenario.control.switching}

    def report(self) -> str:
        f = self.facts
        ttt = self.time_to_target
        lines = [f"status:        {self.status}",
                 f"               {self.message}",
                 f"switch times:  {', '.join(f'{s:.4g}' for s in self.switch_times) or 'none'} "
                 f"(kinematic: {', '.join(f'{s:.4g}' for s in self.kinematic.switch_times) or 'none'})",
                 f"time to target: {'never' if ttt is None else f'{ttt:.6g}'}",
                 f"max torque:    {f['max_torque_fraction']:.3g} of the limit (peak demand "
                 f"{f['max_torque_demand_fraction']:.3g}; saturated in {f['saturated_fraction']:.2%} of steps)",
                 f"speed error:   {f['max_speed_error']:.3g} {speed_unit(self.scenario)} at most (commanded - actual)",
                 f"path distance: {f['path_distance']:.3g} from the kinematic path "
                 f"({f['path_distance'] / f['arm_length']:.2%} of the arm's length)",
                 f"min margin:    {f['min_margin']:.6g} ({'D kept' if f['domain_kept'] else 'D LEFT'})",
                 f"speed:         {f['realtime_factor']:.3g} simulated seconds per wall second"]
        if f.get("min_clearance") is not None:
            lines.append(f"min clearance: {f['min_clearance']:.6g} from the nearest obstacle "
                         f"({'kept' if f['clearance_kept'] else 'OBSTACLE HIT'})")
        if f.get("min_shape_clearance") is not None:
            at, c = f["shape_clearance_at"], f["contacts"]
            touch = "no contact in MuJoCo" if c["first"] is None else (
                f"MuJoCo contact: {' and '.join(c['first']['geoms'])} from t = {c['first']['t']:.4g}, "
                f"{c['physics_steps']} physics steps, {c['max_depth']:.3g} deep")
            lines.append(f"shapes:        min clearance {f['min_shape_clearance']:.6g} (link {at['link']} and "
                         f"{at['shape']} at t = {at['t']:.4g}; {'kept' if f['shapes_kept'] else 'HIT'}); {touch}")
        if f.get("min_workspace_margin") is not None:
            lines.append(f"workspace box: min margin {f['min_workspace_margin']:.6g} "
                         f"({'kept' if f['workspace_kept'] else 'LEFT'})")
        if f.get("min_self_clearance") is not None:
            lines.append(f"own links:     min clearance {f['min_self_clearance']:.6g} beyond 2 x link_radius "
                         f"({'kept' if f['self_kept'] else 'LINKS MET'})")
        return "\n".join(lines)

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["t", "mode", "x", "y"] + self.state_names)
        for k in range(len(self.t)):
            w.writerow([repr(float(self.t[k])), int(self.mode[k]), repr(float(self.end_effector[k, 0])),
                        repr(float(self.end_effector[k, 1]))] + [repr(float(v)) for v in self.angles[k]])
        return buf.getvalue()



def check_run(scenario, spec: PhysicsSpec, t_final=None) -> float:
    """The run's t_final (default: the scenario's), or a ScenarioError when the run would have no
    control step or too many steps."""
    t_final = scenario.simulation.t_final if t_final is None else t_final
    t_final = checks.positive_option("t_final", t_final)
    steps = t_final * spec.control_rate
    if steps < 1:
        raise ScenarioError(f"`physics.control_rate` = {spec.control_rate!r} Hz gives no control step before "
                            f"t_final = {t_final!r}")
    if steps > MAX_CONTROL_STEPS:
        raise ScenarioError(f"`t_final` x `control_rate` = {steps:.3g} control steps is more than "
                            f"{MAX_CONTROL_STEPS:.0e}; shorten `t_final` or lower the rate")
    if steps * spec.substeps() > MAX_PHYSICS_STEPS:
        raise ScenarioError(f"`physics.timestep` = {spec.timestep!r} s makes {steps * spec.substeps():.3g} physics "
                            f"steps, more than {MAX_PHYSICS_STEPS:.0e}; make it larger or shorten `t_final`")
    return float(t_final)


def run_physics(scenario, spec: PhysicsSpec | None = None, *, t_final: float | None = None,
                progress=False):
    """Run ``scenario`` on the rigid-body arm of ``spec`` (a PhysicsSpec, the ``[physics]`` table as
    a dict, or None for the defaults) to ``t_final``
    (default: the scenario's), and the kinematic reference: a :class:`PhysicsRun`; of several
    arms (``[[arms]]``, every arm on its own base in one MuJoCo model, driven by the composite's
    commands: :class:`~armnav.run.arms_controller.ArmsController`), an
    :class:`~armnav.physics.arms_run.ArmsPhysicsRun` holding one PhysicsRun per arm. Invalid input raises
    ScenarioError before any work (and so does a missing mujoco)."""
    from ..scenario.arms import ArmsScenario
    from ..scenario.schema import Scenario
    from ..run.driver import simulate
    from .mjcf import resolve_arm
    if not isinstance(scenario, (Scenario, ArmsScenario)):
        raise TypeError(f"`scenario` must be an armnav.Scenario, got {type(scenario).__name__}")
    spec = PhysicsSpec() if spec is None else PhysicsSpec.from_table(spec) if isinstance(spec, dict) else spec
    if not isinstance(spec, PhysicsSpec):
        raise TypeError(f"`spec` must be a PhysicsSpec, a [physics] table (dict) or None, got {type(spec).__name__}")
    arms = scenario.arms
    if len(arms) == 1:   # a one-arm [[arms]] scenario is that arm's own (MATH.md section 11)
        scenario = arms[0]
    phys = [resolve_arm(spec, sc, a, len(arms)) for a, sc in enumerate(arms)]
    phys = phys[0] if len(arms) == 1 else phys
    t_final = check_run(scenario, spec, t_final)
    mujoco = import_mujoco()
    model = mujoco.MjModel.from_xml_string(mjcf(scenario, spec))
    kin = simulate(scenario, t_final=t_final)
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda msg: None)   # an unstable step is reported as the run's `failed` message
    try:
        return _run(mujoco, model, scenario, spec, phys, t_final, kin, progress)
    finally:
        mujoco.set_mju_user_warning(previous)


def _run(mujoco, model, scenario, spec, phys, t_final, kin, progress):
    if callable(progress):
        report = progress
        run = _loop(mujoco, model, scenario, spec, phys, t_final, kin, report)
    elif progress:
        from ..support.progress import time_progress
        with time_progress(t_final) as report:
            run = _loop(mujoco, model, scenario, spec, phys, t_final, kin, report)
    else:
        run = _loop(mujoco, model, scenario, spec, phys, t_final, kin, None)
    return run


class _Plant:
    """The arms as the loop sees them: the controller (one arm's or the composite's), each arm's
    slice of the stacked joint states (MuJoCo's qpos, qvel, ctrl follow the MJCF's order: arm 1's
    joints, then arm 2's, ...), and what each arm reports."""

    def __init__(self, scenario):
        self.arms = scenario.arms
        self.k = len(self.arms)
        if self.k == 1:
            self.ctl = Controller(scenario)
        else:
            from ..run.arms_controller import ArmsController
            self.ctl = ArmsController(scenario)
        sizes = [sc.arm.n for sc in self.arms]
        cuts = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.cuts = [slice(int(cuts[a]), int(cuts[a + 1])) for a in range(self.k)]
        self.n = int(cuts[-1])
        self.chains = [sc.arm.chain for sc in self.arms]

    def modes(self) -> tuple:
        return (self.ctl.mode,) if self.k == 1 else self.ctl.modes

    def reached(self) -> list[bool]:
        """Which arms are in their target disk past their landmarks at the last command."""
        return [self.ctl.status == "reached"] if self.k == 1 else list(self.ctl.arm_reached)

    def switch_times(self, a: int) -> list[float]:
        return self.ctl.switch_times if self.k == 1 else self.ctl.switch_times[a]


def _loop(mujoco, model, scenario, spec, phys, t_final, kin, report):
    """The closed loop of one arm (``phys`` its ArmPhysics) or of several (a list, one each);
    one arm's run is a PhysicsRun, several arms' an ArmsPhysicsRun of one PhysicsRun per arm."""
    data = mujoco.MjData(model)
    plant = _Plant(scenario)
    arms, cuts, chains, K = plant.arms, plant.cuts, plant.chains, plant.k
    phys = [phys] if K == 1 else list(phys)
    n = plant.n
    ctl = plant.ctl
    data.qpos[:] = np.concatenate([sc.arm.initial_state for sc in arms])
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    period = 1.0 / spec.control_rate
    sub = spec.substeps()
    steps = int(math.floor(t_final * spec.control_rate + 1e-9))
    keep = max(1, int(round(spec.control_rate / RECORD_RATE)))
    kv = np.concatenate([p.servo_gain for p in phys])
    limit = np.concatenate([p.torque_limit for p in phys])
    obstacles = tuple(getattr(arms[0], "obstacles", ()))   # shared by every arm
    ob_radii = np.array([ob.radius for ob in obstacles], float)
    mocap_rows, movers = mocap_centers(model, obstacles)
    chunk_o = None   # (CHUNK, m, 2): o(t) of every obstacle at the chunk's control steps

    chunk_q = np.empty((CHUNK, n))
    ee_all = np.empty((K, steps + 1, 2))
    kept_t, kept_q, kept_mode, kept_tau, kept_err = [], [], [], [], []
    from ._track import COMMAND, DEMAND, ERR, INTERVAL_ERR, INTERVAL_TAU, NACC, SATURATED, TAU, demand, track
    acc = np.zeros((K, NACC))   # each arm's own: its torques and speed errors
    tau_abs = np.zeros(n)
    # MjData's arrays stay where they are: take the views once (each attribute access builds one)
    qpos, qvel, ctrl, force, step = data.qpos, data.qvel, data.ctrl, data.actuator_force, mujoco.mj_step
    command = np.zeros(n)
    per_arm = [(command[c], qvel[c], force[c], kv[c], limit[c], acc[a], tau_abs[c]) for a, c in enumerate(cuts)]
    min_clear = np.full(K, math.inf)
    min_joint = np.full(K, math.inf)      # each arm's smallest joint-limit margin S_k
    arm_gap, arm_gap_at = math.inf, None  # several arms: the smallest d - r_a - r_b, where and when
    min_margin = math.inf
    ttt = None
    ttt_arm = [None] * K
    left = left_phi = None
    stall_since = None
    filled = 0
    wall = _time.perf_counter()
    pair_args = None if K == 1 else ctl.model.args((1,) * K)   # the pairs' geometry: any modes
    geo = _Shapes(arms[0], model)   # polygons, walls, the workspace box (MATH.md section 12)

    def flush(upto):
        """Bookkeeping of the control steps in chunk_q[:filled]: end effectors, clearances."""
        nonlocal arm_gap, arm_gap_at
        if not filled:
            return
        for a, (c, chain) in enumerate(zip(cuts, chains)):
            q = chunk_q[:filled, c]
            pts = chain.positions(q)
            ee_all[a, upto - filled:upto] = pts[:, -1]
            if obstacles:   # each obstacle where it is at each control step (moving ones too)
                d = obstacle_distances(pts, chunk_o[:filled, None]) - ob_radii
                min_clear[a] = min(min_clear[a], float(np.min(d)))
            geo.check(a, pts, (upto - filled) * period, period, arms[a].arm.link_radius)
            if K > 1:
                from ..core.lyapunov import margins_min_many
                min_joint[a] = min(min_joint[a], float(np.min(margins_min_many(ctl.model.models[a], q))))
        if K > 1:
            from ..terms.composite import arm_gaps_many
            gaps, where = arm_gaps_many(np.ascontiguousarray(chunk_q[:filled]), *pair_args)
            i = int(np.argmin(gaps))
            if gaps[i] < arm_gap:
                arm_gap, arm_gap_at = float(gaps[i]), ((upto - filled + i) * period, *(int(v) for v in where[i]))

    k = 0
    diverged = None
    bad_qacc = data.warning[mujoco.mjtWarning.mjWARN_BADQACC]
    mocap_pos = data.mocap_pos
    for k in range(steps + 1):
        t = k * period
        if obstacles and not filled:
            chunk_o = obstacle_track(obstacles, (k + np.arange(CHUNK)) * period)
        phi = qpos.copy()
        if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(qvel))):
            # MuJoCo's state overflowed (huge gravity, gains or masses): a failed run, not a crash
            diverged = t
            k -= 1
            break
        v = ctl.command(phi, t)
        if not math.isfinite(ctl.margin):
            # angles so large that the margins overflow (MuJoCo 4 leaves such a state finite and
            # unflagged): the simulation diverged, whatever MuJoCo's warnings say
            diverged = t
            k -= 1
            break
        chunk_q[filled] = phi
        if movers.size:   # drawn where the controller and the clearance see it during this interval
            mocap_pos[mocap_rows, :2] = chunk_o[filled, movers]
        filled += 1
        mode = plant.modes()
        if ctl.margin < min_margin:
            min_margin = ctl.margin
        if ctl.status == OUTSIDE:
            left, left_phi = t, phi
        if ttt is None and ctl.status == "reached":
            ttt = t
        if K > 1 and ctl.status != OUTSIDE:
            for a, r in enumerate(plant.reached()):
                if r and ttt_arm[a] is None:
                    ttt_arm[a] = t
        if ctl.status == "stalled":
            stall_since = t if stall_since is None else stall_since
        else:
            stall_since = None
        if k % keep == 0 or left is not None or k == steps:
            kept_t.append(t)
            kept_q.append(phi)
            kept_mode.append(mode)
            kept_tau.append(acc[:, INTERVAL_TAU].copy())
            kept_err.append(acc[:, INTERVAL_ERR].copy())
            acc[:, INTERVAL_TAU] = acc[:, INTERVAL_ERR] = 0.0
        if filled == CHUNK:
            flush(k + 1)
            filled = 0
        if left is not None or k == steps:
            break
        ctrl[:] = v
        command[:] = v
        for va, qa, fa, kva, la, acca, ta in per_arm:
            demand(va, qa, kva, la, acca)
        for j in range(1, sub + 1):
            step(model, data)
            more = j < sub
            for va, qa, fa, kva, la, acca, ta in per_arm:
                track(va, qa, fa, kva, la, acca, ta, more)
            if geo.collide and data.ncon:   # a link's capsule touched a polygon or a wall
                geo.contact(data, t + j * period / sub)
        if bad_qacc.number:   # MuJoCo found a NaN or huge acceleration (and reset the state): unstable
            diverged = t + period
            break
        if report is not None and k % 1000 == 0:
            report(t)
    flush(k + 1)
    wall = _time.perf_counter() - wall
    t_end = k * period
    angles = np.array(kept_q)
    modes = np.array(kept_mode, int)
    q_end = data.qpos.copy()
    kin_arms = [kin] if K == 1 else kin.arms
    records = []
    culprit = None
    if left is not None and K > 1:
        culprit, where = _arms_left_where(ctl, left_phi, left)
    for a, (sc, c, chain, p) in enumerate(zip(arms, cuts, chains, phys)):
        ka, h = kin_arms[a], len(sc.landmarks)
        ee = ee_all[a, :k + 1]
        total = float(np.sum(sc.arm.max_lengths()))
        path_d = path_distance(ee, _kinematic_path(ka, total), PATH_SPACING * total)
        x_end = ee[-1]
        # the physical end-effector speed at the end, from the measured joint speeds (eq. 2)
        qa = q_end[c]
        speed = float(np.hypot(*(chain.columns(chain.positions(qa), qa).T @ data.qvel[c])))
        if diverged is not None:
            status, message, stall = "failed", status_message("physics_diverged", t=diverged), None
        elif K == 1:
            status, message, stall = _outcome(ctl, sc, left, left_phi, t_end, x_end, speed, stall_since, limit, h)
        elif a == culprit:
            status, message, stall = "failed", status_message(
                "physics_left_domain", t=left, p=int(modes[-1, a]), where=where, torque=float(np.max(p.torque_limit))), None
        else:
            status, message, stall = _arm_outcome(ctl, a, sc, int(modes[-1, a]), left_phi if left is not None else q_end,
                                                  t_end, x_end, speed, stall_since, h)
        ac = acc[a]
        facts = {
            "max_torque": [float(v) for v in tau_abs[c]],      # N m (a slide's N), per joint, as torque_limit
            "torque_limit": [float(v) for v in p.torque_limit],
            "max_torque_fraction": float(ac[TAU]),
            "max_torque_demand_fraction": float(ac[DEMAND]),
            "saturated_fraction": float(ac[SATURATED]) / max(1, k * sub),
            "max_speed_error": float(ac[ERR]),
            "max_command": float(ac[COMMAND]),
            "kinematic_max_command": float(ka.max_joint_speed),
            "path_distance": float(path_d[0] if path_d[0] > path_d[1] else path_d[1]),
            "path_distance_physical_to_kinematic": float(path_d[0]),
            "path_distance_kinematic_to_physical": float(path_d[1]),
            "arm_length": total,
            # min over the control steps of every S_k (and W_ik); of one of several arms, its S_k
            "min_margin": float(min_margin if K == 1 else min_joint[a]),
            "domain_kept": bool((min_margin if K == 1 else min(min_joint[a], min_clear[a])) > 0),
            "min_clearance": None if not obstacles else float(min_clear[a]),
            "clearance_kept": True if not obstacles else bool(min_clear[a] > 0),
            "control_rate": spec.control_rate,
            "physics_timestep": spec.physics_timestep(),
            "control_steps": k,
            "wall_time": wall,
            "realtime_factor": t_end / wall if wall > 0 else math.inf,
            "servo_gain": [float(v) for v in p.servo_gain],
            "link_masses": [float(v) for v in p.mass],
        }
        if obstacles and not facts["clearance_kept"] and status == "reached":
            status, message = "failed", message + status_message("physics_obstacle_hit", clearance=min_clear[a])
        facts.update(geo.facts(a))
        hit = geo.hit(a)
        if hit is not None:   # never a success; and said, whatever the outcome
            status, message = "failed" if status == "reached" else status, message + hit
        qa_kept = angles[:, c]
        records.append(PhysicsRun(scenario=sc, spec=spec, status=status, message=message, t=np.array(kept_t),
                                  angles=qa_kept, end_effector=chain.positions(qa_kept)[:, -1],
                                  mode=modes[:, a], switch_times=[float(s) for s in plant.switch_times(a)],
                                  time_to_target=ttt if K == 1 else ttt_arm[a], kinematic=ka, facts=facts,
                                  torque=np.array([r[a] for r in kept_tau]),
                                  speed_error=np.array([r[a] for r in kept_err]), stall=stall))
    if K == 1:
        return records[0]
    from .arms_run import ArmsPhysicsRun
    return ArmsPhysicsRun.assemble(scenario, spec, records, kin, min_margin=min_margin, arm_gap=arm_gap,
                                   arm_gap_at=arm_gap_at, diverged=diverged, time_to_target=ttt,
                                   facts={"control_rate": spec.control_rate,
                                          "physics_timestep": spec.physics_timestep(), "control_steps": k,
                                          "wall_time": wall,
                                          "realtime_factor": t_end / wall if wall > 0 else math.inf})


class _Shapes:
    """The physical arm against the world of MATH.md section 12 (:class:`armnav.run.model.Geometry`,
    :func:`armnav.core.clearance.geometry_gaps`): each link's clearance from every polygon and wall
    (its distance less ``link_radius``, the capsule's), every joint's margin inside the workspace
    box and, with ``self_collision``, the smallest distance of two links that are not neighbours
    less 2 ``link_radius``, at every control step; and MuJoCo's contacts of the links' capsules
    with the shapes' geoms at every physics step (:mod:`.mjcf`: they collide, so a contact pushes
    the arm back as a real wall would)."""

    def __init__(self, scenario, model):
        from ..run.model import Geometry
        self.geometry = Geometry.of(scenario)
        g = self.geometry
        self.names = {} if g is None else {**{("polygon", k): n for k, n in enumerate(g.polygon_names)},
                                           **{("wall", k): n for k, n in enumerate(g.wall_names)}}
        self.collide = bool(self.names)
        self.model = model
        self.clear, self.clear_at, self.box, self.own = {}, {}, {}, {}
        self.steps, self.first, self.depth = 0, None, 0.0

    def check(self, a, pts, t0, period, link_radius):
        """Arm a's joint positions pts (k, n+1, 2) at the control steps from t0."""
        if self.geometry is None:
            return
        for kind, j, gap, _ in geometry_gaps(pts, self.geometry):
            if kind == "workspace":
                self.box[a] = min(self.box.get(a, math.inf), float(np.min(gap)))
            elif kind == "self":
                self.own[a] = min(self.own.get(a, math.inf), float(np.min(gap)))
            else:
                d = gap - link_radius   # (k, n): the capsule's clearance
                i, link = np.unravel_index(int(np.argmin(d)), d.shape)
                if d[i, link] < self.clear.get(a, math.inf):
                    self.clear[a] = float(d[i, link])
                    self.clear_at[a] = {"t": float(t0 + i * period), "link": int(link) + 1,
                                        "shape": self.names[kind, j]}

    def contact(self, data, t):
        """Count a physics step with contacts; keep the first pair and the deepest penetration."""
        self.steps += 1
        dist = data.contact.dist[:data.ncon]
        self.depth = max(self.depth, float(-np.min(dist)))
        if self.first is None:
            c = data.contact[0]
            names = [self.model.geom(int(g)).name.removesuffix("_collision") for g in (c.geom1, c.geom2)]
            self.first = {"t": float(t), "geoms": names}

    def facts(self, a) -> dict:
        out = {}
        if self.collide:
            out.update(min_shape_clearance=self.clear[a], shape_clearance_at=self.clear_at[a],
                       shapes_kept=bool(self.clear[a] > 0),
                       contacts={"physics_steps": self.steps, "first": self.first, "max_depth": self.depth})
        if a in self.box:
            out.update(min_workspace_margin=self.box[a], workspace_kept=bool(self.box[a] > 0))
        if a in self.own:
            out.update(min_self_clearance=self.own[a], self_kept=bool(self.own[a] > 0))
        return out

    def hit(self, a) -> str | None:
        """What the message adds when the arm met a shape (by the geometry, by MuJoCo's contacts)
        or left the box, else None."""
        out = ""
        if self.collide and not self.clear[a] > 0:
            at = self.clear_at[a]
            out += status_message("physics_shape_hit", link=at["link"], shape=at["shape"], clearance=self.clear[a],
                                  t=at["t"])
        if self.collide and self.first is not None:
            out += status_message("physics_shape_contact", first=" and ".join(self.first["geoms"]),
                                  t=self.first["t"], steps=self.steps)
        if a in self.box and not self.box[a] > 0:
            out += status_message("physics_left_box", margin=self.box[a])
        if a in self.own and not self.own[a] > 0:
            out += status_message("physics_self_hit", clearance=self.own[a])
        return out or None


def _arms_left_where(ctl, q, t):
    """(arm, where) of several arms' state q outside D at t: an arm's own joint limit or
    obstacle (its one-arm check), else the closest pair of one arm's link and another's point."""
    from ..core.closed_loop import ModeDynamics
    from ..run.arms_model import point_name
    from ..terms.composite import arm_gaps_many
    m = ctl.model
    for a, (bare, p, qa) in enumerate(zip(m.bare, ctl.modes, m.split(np.asarray(q, float)))):
        bad = ModeDynamics(bare, p).outside(qa, t, f"arm {a + 1}'s ")
        if bad is not None:
            return a, f"{bad.what}{bad.why}"
    gaps, where = arm_gaps_many(np.ascontiguousarray(q, dtype=float)[None, :], *m.args(ctl.modes))
    a, link, b, j = (int(v) for v in where[0])
    return a, (f"arm {a + 1}'s link {link + 1} within r_a + r_b of {point_name(j, m.models[b].n)} of arm {b + 1}, "
               f"clearance {float(gaps[0]):.3g}")


def _arm_outcome(ctl, a, sc, p, q, t_end, x_end, speed, stall_since, h):
    """(status, message, stall) of arm a of several at the end of a run that kept D."""
    return _verdict(sc, p, ctl.arm_reached[a], lambda: float(ctl.goal_gaps(q)[a]), t_end, x_end, speed,
                    ctl.stall_speed, stall_since is not None, stall_since, h)


def _outcome(ctl, scenario, left, left_phi, t_end, x_end, speed, stall_since, limit, h):
    p = ctl.mode
    if left is not None:
        return ("failed", status_message("physics_left_domain", t=left, p=p, where=_worst_joint(ctl.model, left_phi, left),
                                         torque=float(np.max(limit))), None)
    return _verdict(scenario, p, ctl.status == "reached", ctl.goal_gap, t_end, x_end, speed, ctl.stall_speed,
                    ctl.status == "stalled", stall_since, h)


def _verdict(scenario, p, reached, goal_gap, t_end, x_end, speed, stall_speed, stalled, stall_since, h):
    """(status, message, stall) of an arm in mode p that kept D: reached, stalled (the command
    vanished, or the motors do not move it) or timeout; ``goal_gap()`` its gap to its mode's goal."""
    if reached:
        via = f"through all {h} landmarks" if h > 1 else "through its landmark" if h else "(no landmarks)"
        return "reached", status_message("physics_reached", via=via, t_end=t_end,
                                         dist=math.dist(x_end, scenario.target.center)), None
    gap = goal_gap()
    need = f"landmark {landmark_label(scenario, p)}" if p <= h else "the target"
    if stalled or speed < stall_speed:
        since = t_end if stall_since is None else stall_since
        why = status_message("physics_stall_minimum" if stalled else "physics_stall_motors")
        return ("stalled", status_message("physics_stalled", p=p, x=x_end[0], y=x_end[1], gap=gap, need=need, why=why),
                {"mode": p, "t": float(since), "gap": float(gap), "reason": why})
    return "timeout", status_message("physics_timeout", t_end=t_end, p=p, gap=gap, need=need), None


def _worst_joint(m, phi, t=0.0):
    from ..core.closed_loop import ModeDynamics, constraint_name
    from ..core.lyapunov import joint_margins
    w = ModeDynamics(m, 1).clearances(phi, t)
    if w.size and np.min(w) <= 0:
        i, k = divmod(int(np.argmin(w)), m.m)
        return f"link {i + 1} inside obstacle {k + 1}'s safety disk"
    s = joint_margins(m, phi)
    joint, name = constraint_name(int(np.argmin(s)), m)
    return f"joint {joint}: {name} = {float(np.min(s)):.3g}"


def _kinematic_path(kin, total):
    """The kinematic end-effector path, sampled finely enough to compare curves with."""
    t = np.asarray(kin.t, float)
    x = kin.end_effector
    chord = np.hypot(*np.diff(x, axis=0).T)
    k = np.maximum(1, np.ceil(chord / (10 * PATH_SPACING * total))).astype(int)
    fine = np.concatenate([np.linspace(a, b, m, endpoint=False) for a, b, m in zip(t[:-1], t[1:], k)] + [t[-1:]])
    return kin.scenario.arm.chain.positions(kin.at(fine))[:, -1]


def resample(path: np.ndarray, spacing: float) -> np.ndarray:
    """The polyline ``path`` (k, 2) with points inserted so that none is more than ``spacing``
    from the next (linear in between)."""
    seg = np.diff(path, axis=0)
    m = np.maximum(1, np.ceil(np.hypot(*seg.T) / spacing)).astype(int)
    idx = np.repeat(np.arange(len(seg)), m)
    frac = np.concatenate([np.arange(j) / j for j in m]) if len(seg) else np.zeros(0)
    return np.concatenate([path[idx] + seg[idx] * frac[:, None], path[-1:]])


def path_distance(a: np.ndarray, b: np.ndarray, spacing: float) -> tuple[float, float]:
    """How far curve a strays from curve b and b from a (directed Hausdorff distances of the
    polylines, each resampled to ``spacing``; exact to within spacing / 2)."""
    from scipy.spatial import cKDTree
    a, b = resample(a, spacing), resample(b, spacing)
    return float(np.max(cKDTree(b).query(a)[0])), float(np.max(cKDTree(a).query(b)[0]))
