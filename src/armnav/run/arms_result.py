"""The record and the outcome of a run of several arms (MATH.md section 11).

:class:`ArmsResult` holds the common times, every arm's record (a one-arm
:class:`~armnav.run.result.Result` each, on the common times: its status, switch times, end
effector, joint positions, L_a), the proof check on the composite L = sum_a L_a (within every
combination of modes), and the smallest arm-to-arm clearance with where it happened.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field

import numpy as np

from ..support.files import write_text
from ..core.lyapunov import margins_min_many
from ..core.clearance import distances
from .outcome import _lyapunov_check, _samples, _step_facts, contact_tolerance, time_drift, world_clearances
from .result import DenseOutput, Result, _jsonable
from ..scenario.schema import landmark_label
from ..support.status import Status, message as _message
from ..core.switching import disk_gap, target_gap
from .arms_model import point_name as _point_name

LYAPUNOV_RTOL = 1e-6   # as armnav.simulate's
WORST = (Status.REACHED, Status.TIMEOUT, Status.STALLED, Status.FAILED)   # better first


class _ArmDense:
    """One arm's slice of the composite's dense output (what ``Result.at`` calls)."""

    def __init__(self, dense: DenseOutput, lo: int, hi: int):
        self.dense, self.lo, self.hi = dense, lo, hi
        self.starts, self.end = dense.starts, dense.end

    def __call__(self, times):
        return self.dense(times)[:, self.lo:self.hi]


@dataclass(eq=False)
class ArmsResult:
    """A run of several arms: ``.status`` (reached when every arm reached, else the worst
    outcome, the message naming the arm), ``.t``, ``.arms`` (one record per arm, on ``.t``)."""

    scenario: object
    status: Status
    message: str
    t: np.ndarray = field(repr=False)
    arms: list = field(repr=False)
    lyapunov: np.ndarray = field(repr=False)        # the composite L at every sample
    lyapunov_nonincreasing: bool = True
    lyapunov_max_rise: float = 0.0
    min_arm_clearance: float = float("inf")         # min over samples, pairs: d - r_a - r_b
    arm_clearance_at: dict | None = None            # where: t, arm, link, other arm, point
    domain_kept: bool = True
    method: str = ""
    nfev: int = 0
    njev: int = 0
    dense: object = field(default=None, repr=False)
    gaps: np.ndarray | None = field(default=None, repr=False)   # arm_clearance at each sample

    in_arms_tables = True   # the record of an [[arms]] scenario (K = 1 included)

    @property
    def n_arms(self) -> int:
        return len(self.arms)

    @property
    def proof_ok(self) -> bool:
        """dL/dt <= 0 within every combination of modes, D kept, arms and obstacles cleared."""
        return self.lyapunov_nonincreasing and self.domain_kept and all(r.clearance_kept for r in self.arms)

    @property
    def switch_times(self) -> list[list[float]]:
        return [r.switch_times for r in self.arms]

    @property
    def arm_clearance(self) -> np.ndarray:
        """At every sample, the smallest d - r_a - r_b over every link of one arm and every point
        of another (what ``min_arm_clearance`` is the minimum of, at the samples)."""
        return self.gaps

    @property
    def time_to_target(self) -> float | None:
        """When the last arm entered its target disk (None unless every arm did)."""
        times = [r.time_to_target for r in self.arms]
        return None if any(x is None for x in times) else max(times)

    @property
    def min_margin(self) -> float:
        """The smallest joint-limit margin of any arm over the run."""
        return min(r.min_margin for r in self.arms)

    @property
    def landmarks_visited(self) -> int:
        """Landmarks passed, summed over the arms."""
        return sum(min(len(r.switch_times), len(r.scenario.landmarks)) for r in self.arms)

    def joint_positions(self) -> list[np.ndarray]:
        """Every arm's joint positions (k, n_a+1, 2) on the common times."""
        return [r.joint_positions() for r in self.arms]

    def at(self, times) -> np.ndarray:
        """The stacked joint states of every arm at any times within the run (dense output)."""
        return np.concatenate([r.at(times) for r in self.arms], axis=-1)

    def summary(self) -> dict:
        """JSON-ready facts: the composite's, then every arm's (its one-arm summary)."""
        from ..support.strict_json import finite_or_none
        out = {"status": self.status.value, "message": self.message, "n_arms": self.n_arms,
               "final_time": float(self.t[-1]), "lyapunov_nonincreasing": bool(self.lyapunov_nonincreasing),
               "lyapunov_max_rise": float(self.lyapunov_max_rise), "lyapunov_tolerance": LYAPUNOV_RTOL,
               "domain_kept": bool(self.domain_kept), "min_arm_clearance": float(self.min_arm_clearance),
               "arm_clearance_at": _jsonable(self.arm_clearance_at), "arm_beta": self.scenario.arm_beta,
               "link_radii": list(self.scenario.link_radii), "method": self.method,
               "n_evaluations": int(self.nfev), "arms": [r.summary() for r in self.arms]}
        return finite_or_none(out)

    def report(self) -> str:
        lines = [f"status:        {self.status}", f"               {self.message}"]
        for a, r in enumerate(self.arms):
            sw = ", ".join(f"{s:.4g}" for s in r.switch_times) or "none"
            x, y = r.final_end_effector
            lines.append(f"arm {a + 1}: {r.status} at ({x:.6g}, {y:.6g}); switch times {sw}")
            if r.min_clearance is not None:   # to the disks, polygons, walls, the box, its own links
                cert = ("; certified (eq. 8'): " + ", ".join(f"mode {b['mode']} >= {b['bound']:.3g}"
                                                            for b in r.clearance_bounds)) if r.clearance_bounds else ""
                lines.append(f"       min clearance {r.min_clearance:.6g} ({'kept' if r.clearance_kept else 'CONTACT'})"
                             f"{cert}")
        proof = "yes" if self.lyapunov_nonincreasing else f"NO (max rise {self.lyapunov_max_rise:.3g})"
        lines.append(f"L = sum of the arms' L_a non-increasing in every combination of modes: {proof}")
        where = self.arm_clearance_at
        if where:
            reach = self.scenario.link_radii[where["arm"] - 1] + self.scenario.link_radii[where["other_arm"] - 1]
            touch = " (CONTACT)" if self.min_arm_clearance <= SQUEEZE * reach else ""
            lines.append(f"min arm-to-arm clearance: {self.min_arm_clearance:.6g} at t = {where['t']:.6g} "
                         f"(link {where['link']} of arm {where['arm']} and {where['point_name']} of arm "
                         f"{where['other_arm']}){touch}")
        return "\n".join(lines)

    def to_csv(self) -> str:
        """``t``, the composite ``L``, then per arm a: ``arm<a>_mode, arm<a>_x, arm<a>_y``, its
        joint states (``arm<a>_phi_i`` / ``arm<a>_l_i``) and ``arm<a>_L``."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        head = ["t", "L"]
        for a, r in enumerate(self.arms):
            p = f"arm{a + 1}_"
            head += [p + "mode", p + "x", p + "y"] + [p + s for s in r.state_names] + [p + "L"]
        w.writerow(head)
        for k in range(len(self.t)):
            row = [repr(float(self.t[k])), repr(float(self.lyapunov[k]))]
            for r in self.arms:
                row += [int(r.mode[k]), repr(float(r.end_effector[k, 0])), repr(float(r.end_effector[k, 1]))]
                row += [repr(float(v)) for v in r.angles[k]] + [repr(float(r.lyapunov[k]))]
            w.writerow(row)
        return buf.getvalue()

    def write_csv(self, path) -> None:
        write_text(path, self.to_csv())

    # -- hand-offs to the presentation (as Result's) ---------------------------------------------

    def plot_workspace(self, ax=None, **kw):
        """Every arm in its own colour, with its landmarks, target, path and snapshots."""
        from ..present import figures as plotting
        return plotting.workspace(self, ax=ax, **kw)

    def plot_angles(self, **kw):
        """The joint states over time, one panel per arm."""
        from ..present import figures as plotting
        return plotting.angles(self, **kw)

    def plot_lyapunov(self, **kw):
        """The composite L and every L_a, the margins and the arm-to-arm clearance over time."""
        from ..present import figures as plotting
        return plotting.lyapunov(self, **kw)

    def save_figures(self, out_dir) -> list:
        """``workspace.png``, ``angles.png`` and ``lyapunov.png`` in ``out_dir``."""
        from ..present import figures as plotting
        return plotting.save_all(self, out_dir)

    def animate(self, path, *, fps: float | None = None, duration: float | None = None, **kw):
        """A GIF of every arm moving (and an MP4 beside it when ffmpeg is available)."""
        from ..present import animation
        return animation.animate(self, path, fps=animation.FPS if fps is None else fps,
                                 duration=animation.DURATION if duration is None else duration, **kw)

    def write_trajectory(self, path, rate: float | None = None, *, progress: bool = False):
        """Every arm's joints as one JointTrajectory-shaped JSON and its CSV (names
        ``arm<a>_joint_i``, as the URDF and MJCF of several arms); see ``Result.write_trajectory``."""
        from ..present import export
        return export.write_trajectory(self, path, export.DEFAULT_RATE if rate is None else rate,
                                       progress=progress)

    def write_summary(self, path) -> None:
        from ..support.strict_json import dumps
        write_text(path, dumps(self.summary(), indent=2) + "\n")


def arm_clearances(model, combos, t, y, combo):
    """Per sample, the smallest d - r_a - r_b over every link of one arm and every point of
    another (``terms.arms.arm_gaps_many``), and where the smallest of all is: (gaps (k,), where
    dict or None)."""
    gaps = np.empty(len(t))
    rows = np.empty((len(t), 4), np.int64)
    for c in np.unique(combo):
        sel = combo == c
        prm, fixed, jt, tp, toff = model.args(combos[c])
        gaps[sel], rows[sel] = model.math.arm_gaps_many(np.ascontiguousarray(y[sel]), prm, fixed, jt, tp, toff)
    if model.k < 2 or not len(t):
        return gaps, None
    i = int(np.argmin(gaps))
    a, link, b, j = (int(v) for v in rows[i])
    return gaps, {"t": float(t[i]), "arm": a + 1, "link": link + 1, "other_arm": b + 1, "point": j,
                  "point_name": _point_name(j, model.models[b].n), "clearance": float(gaps[i])}


def arm_clearance_bounds(sc, bare, a, combos, t, q, combo, lyap, drift=None):
    """What the floor of eq. (8') certifies of arm a's clearance to the disks, polygons, walls,
    the box and its own links, per run of one mode combination (MATH.md sections 11 and 12): arm
    a's barriers enter L_a with the weight eps_a, every L_b >= 0, so ``eps_a beta psi(W) <= L_a <=
    L``, and the composite L is what cannot rise within the combination. That is
    :func:`armnav.run.outcome.clearance_bounds` with the composite's L (``lyap``, at the natural
    steps ``t``, ``drift`` its dL/dt|_q share) and arm a's own clearances ``q`` (k, n_a); each
    entry is one run of arm a's own mode (``mode``), the least over the combinations within it.
    None when arm a has nothing to keep clear of."""
    if not bare.m and bare.geometry is None:
        return None
    from .outcome import clearance_bounds
    _, safe, _ = world_clearances(sc, bare, q, np.asarray(t, float))
    out = clearance_bounds(bare.math.floor(bare), bare.obstacle_beta, bare.obstacle_radii, t, combo, lyap, safe,
                           drift, geometry=bare.geometry)
    merged = []
    for e in out:   # the combinations in which arm a stays in one mode: one entry, the least of them
        e["mode"] = int(combos[e["mode"]][a])
        if merged and merged[-1]["mode"] == e["mode"]:
            last = merged[-1]
            last.update(t_end=e["t_end"], bound=min(last["bound"], e["bound"]),
                        measured=min(last["measured"], e["measured"]))
        else:
            merged.append(e)
    return merged


def _arm_record(sc, m, rule, a, t, q, mode, lyap, switches, dense, lo, hi, method, status, message, stall,
                peak_speed, bare=None, bounds=None):
    """Arm a's one-arm Result on the common times. Its ``lyapunov`` is L_a, whose own check
    (``lyapunov_nonincreasing``, ``lyapunov_max_rise``) is a report only: the proof is on the
    sum (the ArmsResult's), and one arm's L_a may rise while the others' fall faster. In a world
    of polygons, walls, a box or with self-collision (``bare``, its model without the other
    arms' disks, has ``geometry``) its clearance is to every kind, the closest pair named, as one
    arm's (:func:`armnav.run.outcome.world_clearances`)."""
    pos = m.chain.positions(q)
    x = pos[:, -1, :]
    margin = margins_min_many(m, q)
    clearance, min_clearance, kept = None, None, True
    if sc.obstacles:
        from ..core.clearance import track
        centers = track(sc.obstacles, np.asarray(t, float))   # (k, m, 2): where each is at each sample
        radius = np.array([ob.radius for ob in sc.obstacles], float)
        safety = np.array([ob.safety for ob in sc.obstacles], float)
        d = distances(pos, centers[:, None, :, :])            # (k, n, m)
        clearance = np.min(d - radius, axis=(1, 2))
        min_clearance = float(np.min(clearance))
        kept = bool(np.min(d - radius - safety) > contact_tolerance(radius + safety))   # closer is contact
    closest, by_kind = None, None
    if bare is not None and bare.geometry is not None:
        from ..terms.obstacles import CONTACT
        clearance, safe, by_kind = world_clearances(sc, bare, q, np.asarray(t, float))
        min_clearance = float(np.min(clearance))
        kept = bool(np.min(safe) > max(contact_tolerance(bare.obstacle_radii), CONTACT * bare.geometry.range))
        nearest = min(by_kind, key=lambda kind: by_kind[kind]["safe"])
        closest = {"kind": nearest, **by_kind[nearest]}
    inside = (mode == m.h + 1) & (disk_gap(x.T, m.target, float(m.radii[-1])) <= 0)
    entries = [float(t[i]) for i in np.flatnonzero(inside)[:1]]
    rise = _lyapunov_check(lyap, mode, LYAPUNOV_RTOL)
    return Result(scenario=sc, status=status, message=message, t=t, angles=q, end_effector=x, mode=mode,
                  lyapunov=lyap, margin=margin, switch_times=list(map(float, switches)),
                  time_to_target=entries[0] if entries else None, min_margin=float(np.min(margin)),
                  domain_kept=bool(np.min(margin) > 0), lyapunov_nonincreasing=rise <= LYAPUNOV_RTOL,
                  lyapunov_max_rise=rise, lyapunov_tolerance=LYAPUNOV_RTOL, method=method, nfev=0, stall=stall,
                  dense=_ArmDense(dense, lo, hi), max_joint_speed=peak_speed, clearance=clearance,
                  min_clearance=min_clearance, clearance_kept=kept, clearance_closest=closest,
                  clearance_by_kind=by_kind, clearance_bounds=bounds)


def _arm_outcome(sc, m, rule, a, mode_end, x_end, speed_end, v_stall, stall, t_end):
    """(status, message, stall facts) of arm a at the end of the run (status.MESSAGES)."""
    h = m.h
    gap = target_gap(m, x_end) if mode_end == h + 1 else rule.gap(mode_end, x_end)
    c = m.centers[mode_end - 1]
    if mode_end == h + 1 and gap <= 0:
        via = f"through all {h} landmarks" if h else "(no landmarks)"
        return Status.REACHED, _message("arms_reached_one", via=via, dist=float(np.hypot(*(x_end - m.target))),
                                        t_end=t_end), None
    name = landmark_label(sc, mode_end) if mode_end <= h else None
    need = rule.describe(mode_end, name) if mode_end <= h else "entering the target disk"
    if stall is not None or speed_end < v_stall:
        where = f"landmark {name} at ({c[0]:g}, {c[1]:g})" if mode_end <= h else f"the target at ({c[0]:g}, {c[1]:g})"
        t_s = float(t_end if stall is None else stall)
        facts = {"mode": int(mode_end), "t": t_s, "gap": float(gap),
                 "landmark": mode_end if mode_end <= h else None, "speed_threshold": float(v_stall)}
        return Status.STALLED, _message("arms_stalled_one", p=mode_end, t_stall=t_s, x=x_end[0], y=x_end[1],
                                        gap=gap, need=need, where=where), facts
    if mode_end == h + 1:
        return Status.TIMEOUT, _message("timeout_target", t_end=t_end, p=mode_end, gap=gap), None
    return Status.TIMEOUT, _message("timeout_landmark", t_end=t_end, p=mode_end, gap=gap, need=need, name=name,
                                    cx=c[0], cy=c[1]), None


def _composite_lyapunov(model, combos, t, y, combo):
    """L and every L_a (k, K) and the composite margin at the samples."""
    lyap = np.empty((len(t), model.k))
    margin = np.empty(len(t))
    for c in np.unique(combo):
        sel = combo == c
        prm, fixed, jt, tp, toff = model.args(combos[c])
        lyap[sel], margin[sel] = model.math.arm_values_many(np.ascontiguousarray(t[sel]), np.ascontiguousarray(y[sel]),
                                                        prm, fixed, jt, tp, toff)
    return lyap, margin


def _time_drift(model, combos, t, y, combo, dense, tol=None):
    """dL/dt|_q's share of the composite L's change between samples (moving obstacles) and its
    quadrature's error bound, by :func:`armnav.run.outcome.time_drift`; None when L does not
    depend on t."""
    if model.time_breaks is None or len(t) < 2:
        return None
    return time_drift(lambda ts, ys, cs: _composite_lyapunov(model, combos, ts, ys, cs)[0].sum(axis=1), t, y, combo,
                      dense, tol)


def _noise(model, combos, t, y, combo, rtol, atol):
    """As :func:`armnav.run.outcome._tolerance_noise`, for the composite L: how much the local
    error an accepted step may carry can raise L."""
    def noise(j):
        out = np.empty(len(j))
        for r, i in enumerate(j):
            prm, fixed, jt, tp, toff = model.args(combos[combo[i + 1]])
            q = y[i + 1]
            sc = atol + rtol * np.maximum(np.abs(y[i]), np.abs(q))
            g = model.math.gradient_at(float(t[i + 1]), q, prm, fixed, jt, tp, toff)
            norm = float(np.sqrt(np.sum((sc * g) ** 2)))
            e = np.sqrt(q.size) * sc * sc * g / norm if norm > 0 else sc
            lq = model.math.value_at(float(t[i + 1]), q, prm, fixed, jt, tp, toff)[0]
            out[r] = max(abs(model.math.value_at(float(t[i + 1]), q + e, prm, fixed, jt, tp, toff)[0] - lq),
                         abs(model.math.value_at(float(t[i + 1]), q - e, prm, fixed, jt, tp, toff)[0] - lq))
        return out
    return noise


def _peak_speeds(model, combos, t, y, combo):
    """Each arm's largest joint speed max_i |q_i'| over the samples (inside D)."""
    peak = np.zeros(model.k)
    vmax = np.zeros(0) if model.vmax is None else model.vmax
    for c in np.unique(combo):
        sel = combo == c
        prm, fixed, jt, tp, toff = model.args(combos[c])
        v, margin = model.math.velocities_many(np.ascontiguousarray(t[sel]), np.ascontiguousarray(y[sel]), prm, fixed, jt,
                                          tp, toff, model.gain, vmax)
        v = v[margin > 0]
        if len(v):
            peak = np.maximum(peak, [float(np.max(np.abs(va))) for va in model.split(v)])
    return [float(p) for p in peak]


def _failure_culprit(scenario, model, combos, t_end, y_end, combo_end, kind, why):
    """(arm index, message) of a failed run: the arm whose margin is the smallest at the end."""
    prm, fixed, jt, tp, toff = model.args(combos[combo_end])
    lyap, margins = model.math.arm_values_many(np.array([t_end]), y_end[None, :], prm, fixed, jt, tp, toff)
    per = []
    for a, (m, q) in enumerate(zip(model.models, model.split(y_end))):
        per.append(float(np.min(margins_min_many(m, q[None, :]))))
    from .outcome import obstacle_contact
    modes = combos[combo_end]
    if kind == "contact":   # rk4's next step would cross a moving obstacle: (arm, link, obstacle, dt)
        a, i, k, dt = why
        return a, obstacle_contact(scenario.arms[a], model.bare[a], t_end, model.split(y_end)[a], modes[a], (i, k, dt))
    for a, (sc, bare, q) in enumerate(zip(scenario.arms, model.bare, model.split(y_end))):
        why_a = obstacle_contact(sc, bare, t_end, q, modes[a])   # a moving obstacle outran it
        if why_a is not None:
            return a, why_a
    gaps, where = arm_clearances(model, combos, np.array([t_end]), y_end[None, :], np.array([combo_end]))
    if kind in ("domain", "integrator"):
        squeezed = _squeeze(scenario, model, t_end, y_end, per, where)
        if squeezed is not None:
            return squeezed
    if kind == "domain" and where is not None and where["clearance"] <= min(per):
        a, b = where["arm"] - 1, where["other_arm"] - 1
        d = where["clearance"] + scenario.link_radii[a] + scenario.link_radii[b]
        return a, _message("arms_domain_pair", a=a + 1, t=t_end, link=where["link"], d=d, point=where["point_name"],
                           b=b + 1)
    a = int(np.argmin(per))
    if kind == "domain":
        return a, _message("arms_domain", a=a + 1, t=t_end, margin=per[a])
    return a, _message("arms_failed", t=t_end, a=a + 1, why=why)


SQUEEZE = 1e-6   # a joint margin (rad or length) or an arm-to-arm clearance (of r_a + r_b) this small is a squeeze


def _squeeze(scenario, model, t_end, y_end, per, where):
    """(arm index, message) when a run ended (the domain event, or the steps vanishing) with an
    arm squeezed, a state the model can reach (MATH.md section 11, "Squeezes"): two arms' links
    within SQUEEZE (r_a + r_b) of each other, or an arm's joint within SQUEEZE of its limit
    while another arm is near. None otherwise. The message names the arm, the link or joint,
    what squeezes it and the clearance, the same whichever integrator saw it."""
    from ..core.closed_loop import constraint_name
    from ..core.lyapunov import joint_margins
    close = where is not None and where["clearance"] <= SQUEEZE * (
        scenario.link_radii[where["arm"] - 1] + scenario.link_radii[where["other_arm"] - 1])
    tight = [a for a in range(len(per)) if per[a] <= SQUEEZE]
    if not close and not tight:
        return None
    pair = "" if where is None else (f"link {where['link']} of arm {where['arm']} is {where['clearance']:.3g} from "
                                     f"{where['point_name']} of arm {where['other_arm']}")
    if tight:
        a = tight[0]
        q = model.split(y_end)[a]
        s = joint_margins(model.models[a], q)
        k = int(np.argmin(s))
        joint, name = constraint_name(k, model.models[a])
        other = where["other_arm"] if where is not None and where["arm"] - 1 == a else (
            where["arm"] if where is not None else None)
        by = f"arm {other}" if other is not None else "another arm"
        return a, _message("arms_squeezed_joint", a=a + 1, t=t_end, joint=joint, name=name, margin=float(s[k]),
                           by=by, pair=pair)
    a = where["arm"] - 1
    return a, _message("arms_squeezed_pair", a=a + 1, t=t_end, pair=pair, b=where["other_arm"])


def one_arm_result(scenario, one) -> ArmsResult:
    """The ArmsResult of a one-arm ``[[arms]]`` scenario from its arm's own run (K = 1 has no
    pair term, so L is that arm's L_p and it runs on the one-chain model and kernel): the
    record is that run's Result, the composite L its L_p; no other arm, no arm clearance."""
    status = one.status
    message = _message("arms_reached", k=1, arms="arm") if status == Status.REACHED else \
        _message("arms_worst", a=1, message=one.message)
    return ArmsResult(scenario=scenario, status=status, message=message, t=one.t, arms=[one],
                      lyapunov=one.lyapunov, lyapunov_nonincreasing=one.lyapunov_nonincreasing,
                      lyapunov_max_rise=one.lyapunov_max_rise, min_arm_clearance=float("inf"),
                      arm_clearance_at=None, domain_kept=one.domain_kept, method=one.method, nfev=one.nfev,
                      njev=one.njev, dense=one.dense, gaps=np.full(one.t.shape, np.inf))


def assemble_arms(scenario, model, rules, method, pieces, combos, t_eval, switches, *, stall, failure, nfev, njev,
                  v_stall, tolerances):
    """The ArmsResult of the driver's pieces (see :mod:`armnav.run.arms_driver`)."""
    t, y, combo = _samples(pieces, t_eval)
    t_nat, y_nat, combo_nat = _samples(pieces, None) if t_eval is not None else (t, y, combo)
    facts = _step_facts(None, pieces)
    per_arm, margin = _composite_lyapunov(model, combos, t, y, combo)
    lyap = per_arm.sum(axis=1)
    if t_eval is None:
        lyap_nat, margin_nat = lyap, margin
    else:
        pa, margin_nat = _composite_lyapunov(model, combos, t_nat, y_nat, combo_nat)
        lyap_nat = pa.sum(axis=1)
    if facts is not None and t_eval is None:
        lyap_nat = facts[:, 2].copy()
    rtol, atol = tolerances
    dense = DenseOutput(pieces)
    drift = _time_drift(model, combos, t_nat, y_nat, combo_nat, dense, 0.1 * LYAPUNOV_RTOL * np.abs(lyap_nat[:-1]))
    rise = _lyapunov_check(lyap_nat, combo_nat, LYAPUNOV_RTOL, _noise(model, combos, t_nat, y_nat, combo_nat,
                                                                      rtol, atol), drift)
    ok = rise <= LYAPUNOV_RTOL
    gaps, where = arm_clearances(model, combos, t_nat, y_nat, combo_nat)
    if t_eval is not None:
        gaps, w2 = arm_clearances(model, combos, t, y, combo)   # gaps: at the result's samples
        if w2 is not None and (where is None or w2["clearance"] < where["clearance"]):
            where = w2
    min_gap = where["clearance"] if where is not None else float("inf")
    domain_kept = bool(np.min(margin_nat) > 0 and min_gap > 0)
    t_end = float(t_nat[-1])
    y_end = y_nat[-1]
    modes_end = combos[int(combo_nat[-1])]
    dyn_speed = None
    if failure is None:
        from .arms_closed_loop import ArmsDynamics
        dyn = ArmsDynamics(model, modes_end, rules, v_stall)
        v = dyn.velocity(y_end, t_end)[0]
        dyn_speed = []
        for m, q, vq, p in zip(model.models, model.split(y_end), model.split(v), model.positions(y_end)):
            cols = m.chain.columns(p, q)
            dyn_speed.append(float(np.linalg.norm(vq @ cols)))
    culprit = None
    if failure is not None:
        culprit, fail_msg = _failure_culprit(scenario, model, combos, t_end, y_end, int(combo_nat[-1]), *failure)
        if failure[0] == "budget":
            fail_msg = _message("arms_budget", t=t_end, budget=failure[1])
    records = []
    o = model.offsets
    peaks = _peak_speeds(model, combos, t_nat, y_nat, combo_nat)
    for a, (sc, m, rule) in enumerate(zip(scenario.arms, model.models, rules)):
        mode_a = np.array([combos[c][a] for c in combo], int)
        x_end = model.positions(y_end)[a][-1]
        if culprit is not None:
            if a == culprit:
                status, msg, facts_a = Status.FAILED, fail_msg, None
            else:
                status, msg, facts_a = _arm_outcome(sc, m, rule, a, modes_end[a], x_end, np.inf, v_stall, None,
                                                    t_end)
        else:
            status, msg, facts_a = _arm_outcome(sc, m, rule, a, modes_end[a], x_end, dyn_speed[a], v_stall, stall,
                                                t_end)
        bounds = arm_clearance_bounds(sc, model.bare[a], a, combos, t_nat, np.ascontiguousarray(y_nat[:, o[a]:o[a + 1]]),
                                      combo_nat, lyap_nat, None if drift is None else drift[0] + drift[1])
        records.append(_arm_record(sc, m, rule, a, t, np.ascontiguousarray(y[:, o[a]:o[a + 1]]), mode_a,
                                   per_arm[:, a], switches[a], dense, o[a], o[a + 1], method, status, msg, facts_a,
                                   peaks[a], model.bare[a], bounds))
    worst = max(range(len(records)), key=lambda a: WORST.index(records[a].status))
    status = records[worst].status
    if status == Status.REACHED:
        message = _message("arms_reached", k=len(records), arms="arm" if len(records) == 1 else "arms")
    else:
        message = _message("arms_worst", a=worst + 1, message=records[worst].message)
    if not ok:
        message += _message("rk4_lyapunov" if method == "rk4" else "bug_lyapunov", rise=rise)
    out = ArmsResult(scenario=scenario, status=status, message=message, t=t, arms=records, lyapunov=lyap,
                     lyapunov_nonincreasing=ok, lyapunov_max_rise=rise, min_arm_clearance=min_gap,
                     arm_clearance_at=where, domain_kept=domain_kept, method=method, nfev=nfev, njev=njev,
                     dense=dense, gaps=gaps)
    return out
