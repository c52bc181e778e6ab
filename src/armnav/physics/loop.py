"""The closed loop on a rigid-body arm: MuJoCo integrates the arm, the Controller drives it.

At the control rate the :class:`~armnav.run.controller.Controller` reads the joint angles and
sets each joint's velocity-servo target to its command (eq. 12, within the speed limit);
between two reads MuJoCo takes ``substeps`` physics steps, each servo giving the torque
``servo_gain (target - speed)`` clipped at the motor's limit. Nothing of the LbCS math is
repeated here: the commands are the Controller's, i.e. ``simulate``'s right-hand side.

A prismatic joint (MATH.md section 10) is a slide joint of the MJCF (:mod:`.mjcf`): its
state is its link's length, its servo a force (N) and its speed in m/s; the commands are the
Controller's for any mix of joints.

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
from pathlib import Path

import numpy as np

from ..support import checks
from ..run.controller import OUTSIDE, Controller
from ..support.errors import ScenarioError
from ..support.files import write_text
from ..core.clearance import distances as obstacle_distances, track as obstacle_track
from ..scenario.schema import landmark_label
from ..support.status import message as status_message
from .mjcf import mjcf, mocap_centers
from ..scenario.physics_table import PhysicsSpec, resolve, speed_unit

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
class PhysicsRun:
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
        return "\n".join(lines)

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["t", "mode", "x", "y"] + self.state_names)
        for k in range(len(self.t)):
            w.writerow([repr(float(self.t[k])), int(self.mode[k]), repr(float(self.end_effector[k, 0])),
                        repr(float(self.end_effector[k, 1]))] + [repr(float(v)) for v in self.angles[k]])
        return buf.getvalue()

    def summary_json(self) -> str:
        """summary.json's text: strict JSON (a non-finite number is null)."""
        from ..support.strict_json import dumps
        return dumps(self.summary(), indent=2) + "\n"

    def write_summary(self, path) -> None:
        write_text(path, self.summary_json())

    def write_csv(self, path) -> None:
        write_text(path, self.to_csv())

    def save_figures(self, out_dir) -> list[Path]:
        from . import figures
        return figures.save_all(self, out_dir)

    def animate(self, path, *, fps=None, duration=None, **kw):
        from ..present import animation
        return animation.animate(self, path, fps=animation.FPS if fps is None else fps,
                                 duration=animation.DURATION if duration is None else duration, **kw)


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
                progress=False) -> PhysicsRun:
    """Run ``scenario`` on the rigid-body arm of ``spec`` (a PhysicsSpec, the ``[physics]`` table as
    a dict, or None for the defaults) to ``t_final``
    (default: the scenario's), and the kinematic reference. Invalid input raises
    ScenarioError before any work (and so does a missing mujoco)."""
    from ..scenario.schema import Scenario
    from ..run.driver import simulate
    if not isinstance(scenario, Scenario):
        raise TypeError(f"`scenario` must be an armnav.Scenario, got {type(scenario).__name__}")
    spec = PhysicsSpec() if spec is None else PhysicsSpec.from_table(spec) if isinstance(spec, dict) else spec
    if not isinstance(spec, PhysicsSpec):
        raise TypeError(f"`spec` must be a PhysicsSpec, a [physics] table (dict) or None, got {type(spec).__name__}")
    phys = resolve(spec, scenario)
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


def _loop(mujoco, model, scenario, spec, phys, t_final, kin, report):
    data = mujoco.MjData(model)
    n = scenario.arm.n
    ctl = Controller(scenario)
    chain = scenario.arm.chain
    data.qpos[:] = scenario.arm.initial_state
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    period = 1.0 / spec.control_rate
    sub = spec.substeps()
    steps = int(math.floor(t_final * spec.control_rate + 1e-9))
    keep = max(1, int(round(spec.control_rate / RECORD_RATE)))
    kv, limit = phys.servo_gain, phys.torque_limit
    obstacles = tuple(getattr(scenario, "obstacles", ()))
    ob_radii = np.array([ob.radius for ob in obstacles], float)
    mocap_rows, movers = mocap_centers(model, obstacles)
    chunk_o = None   # (CHUNK, m, 2): o(t) of every obstacle at the chunk's control steps

    chunk_q = np.empty((CHUNK, n))
    ee_all = np.empty((steps + 1, 2))
    kept_t, kept_q, kept_mode, kept_tau, kept_err = [], [], [], [], []
    from ._track import COMMAND, DEMAND, ERR, INTERVAL_ERR, INTERVAL_TAU, NACC, SATURATED, TAU, demand, track
    acc = np.zeros(NACC)
    tau_abs = np.zeros(n)
    # MjData's arrays stay where they are: take the views once (each attribute access builds one)
    qpos, qvel, ctrl, force, step = data.qpos, data.qvel, data.ctrl, data.actuator_force, mujoco.mj_step
    min_clear = min_margin = math.inf
    ttt = None
    left = left_phi = None
    stall_since = None
    filled = 0
    wall = _time.perf_counter()

    def flush(upto):
        """Bookkeeping of the control steps in chunk_q[:filled]: end effector, clearance."""
        nonlocal min_clear
        if not filled:
            return
        pts = chain.positions(chunk_q[:filled])
        ee_all[upto - filled:upto] = pts[:, -1]
        if obstacles:   # each obstacle where it is at each control step (moving ones too)
            d = obstacle_distances(pts, chunk_o[:filled, None]) - ob_radii
            min_clear = min(min_clear, float(np.min(d)))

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
        mode = ctl.mode
        if ctl.margin < min_margin:
            min_margin = ctl.margin
        if ctl.status == OUTSIDE:
            left, left_phi = t, phi
        if ttt is None and ctl.status == "reached":
            ttt = t
        if ctl.status == "stalled":
            stall_since = t if stall_since is None else stall_since
        else:
            stall_since = None
        if k % keep == 0 or left is not None or k == steps:
            kept_t.append(t)
            kept_q.append(phi)
            kept_mode.append(mode)
            kept_tau.append(acc[INTERVAL_TAU])
            kept_err.append(acc[INTERVAL_ERR])
            acc[INTERVAL_TAU] = acc[INTERVAL_ERR] = 0.0
        if filled == CHUNK:
            flush(k + 1)
            filled = 0
        if left is not None or k == steps:
            break
        ctrl[:] = v
        demand(v, qvel, kv, limit, acc)
        for j in range(1, sub + 1):
            step(model, data)
            track(v, qvel, force, kv, limit, acc, tau_abs, j < sub)
        if bad_qacc.number:   # MuJoCo found a NaN or huge acceleration (and reset the state): unstable
            diverged = t + period
            break
        if report is not None and k % 1000 == 0:
            report(t)
    flush(k + 1)
    wall = _time.perf_counter() - wall
    ee = ee_all[:k + 1]
    t_end = k * period
    total = float(np.sum(scenario.arm.max_lengths()))
    path_d = path_distance(ee, _kinematic_path(kin, total), PATH_SPACING * total)
    h = len(scenario.landmarks)
    angles = np.array(kept_q)
    x_end = ee[-1]
    # the physical end-effector speed at the end, from the measured joint speeds (eq. 2)
    q_end = data.qpos.copy()
    speed = float(np.hypot(*(chain.columns(chain.positions(q_end), q_end).T @ data.qvel)))
    if diverged is not None:
        status, message, stall = "failed", status_message("physics_diverged", t=diverged), None
    else:
        status, message, stall = _outcome(ctl, scenario, left, left_phi, t_end, x_end, speed, stall_since, limit, h)
    facts = {
        "max_torque": [float(v) for v in tau_abs],      # N m (a slide's N), per joint, as torque_limit
        "torque_limit": [float(v) for v in limit],
        "max_torque_fraction": float(acc[TAU]),
        "max_torque_demand_fraction": float(acc[DEMAND]),
        "saturated_fraction": float(acc[SATURATED]) / max(1, k * sub),
        "max_speed_error": float(acc[ERR]),
        "max_command": float(acc[COMMAND]),
        "kinematic_max_command": float(kin.max_joint_speed),
        "path_distance": float(path_d[0] if path_d[0] > path_d[1] else path_d[1]),
        "path_distance_physical_to_kinematic": float(path_d[0]),
        "path_distance_kinematic_to_physical": float(path_d[1]),
        "arm_length": total,
        "min_margin": float(min_margin),          # min over the control steps of every S_k (and W_ik)
        "domain_kept": bool(min_margin > 0),
        "min_clearance": None if not obstacles else float(min_clear),
        "clearance_kept": True if not obstacles else bool(min_clear > 0),
        "control_rate": spec.control_rate,
        "physics_timestep": spec.physics_timestep(),
        "control_steps": k,
        "wall_time": wall,
        "realtime_factor": t_end / wall if wall > 0 else math.inf,
        "servo_gain": [float(v) for v in phys.servo_gain],
        "link_masses": [float(v) for v in phys.mass],
    }
    if obstacles and not facts["clearance_kept"] and status == "reached":
        status, message = "failed", message + status_message("physics_obstacle_hit", clearance=min_clear)
    return PhysicsRun(scenario=scenario, spec=spec, status=status, message=message, t=np.array(kept_t),
                      angles=angles, end_effector=chain.positions(angles)[:, -1],
                      mode=np.array(kept_mode), switch_times=[float(s) for s in ctl.switch_times],
                      time_to_target=ttt, kinematic=kin, facts=facts, torque=np.array(kept_tau),
                      speed_error=np.array(kept_err), stall=stall)


def _outcome(ctl, scenario, left, left_phi, t_end, x_end, speed, stall_since, limit, h):
    p = ctl.mode
    if left is not None:
        return ("failed", status_message("physics_left_domain", t=left, p=p, where=_worst_joint(ctl.model, left_phi, left),
                                         torque=float(np.max(limit))), None)
    if ctl.status == "reached":
        via = f"through all {h} landmarks" if h > 1 else "through its landmark" if h else "(no landmarks)"
        return "reached", status_message("physics_reached", via=via, t_end=t_end,
                                         dist=math.dist(x_end, scenario.target.center)), None
    gap = ctl.goal_gap()
    need = f"landmark {landmark_label(scenario, p)}" if p <= h else "the target"
    if ctl.status == "stalled" or speed < ctl.stall_speed:
        since = t_end if stall_since is None else stall_since
        why = status_message("physics_stall_minimum" if ctl.status == "stalled" else "physics_stall_motors")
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
