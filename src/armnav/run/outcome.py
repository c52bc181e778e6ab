"""The outcome of a run, decided from the driver's pieces: the samples, the proof checks
(dL_p/dt <= 0 within every mode, D kept, obstacles cleared), the status and its sentence.

:func:`assemble` is what :func:`armnav.simulate` ends with; :func:`failed_result` is the
Result of a run that raised before it could finish. Both return a
:class:`~armnav.run.result.Result`, the record, which holds the data and writes it; what a
status means is worded in :mod:`armnav.support.status`.
"""

from __future__ import annotations

import numpy as np

from ..core.lyapunov import joint_velocity_many, lyapunov_many, margins_min_many
from .result import DenseOutput, Result
from ..scenario.schema import landmark_label
from ..core.speed_limit import limited_velocity_many
from ..support.status import Status, message as _message
from ..core.switching import target_gap
from ..terms.obstacles import CONTACT


def _margins_all(model, phi):
    """min_k S_k for every row of phi (k, n) -> (k,): the margins the integrator enforces (the
    smoothed |phi| of :mod:`armnav.terms.joint_limits`), so that "D kept" means what the run kept."""
    return margins_min_many(model, phi)


def _samples(pieces, t_eval):
    """Concatenate the pieces; a boundary sample belongs to the piece that starts there."""
    ts, ys, ms = [], [], []
    last = len(pieces) - 1
    for i, (p, seg, t0) in enumerate(pieces):
        t1 = float(seg.t[-1])
        if t_eval is None:
            keep = slice(None) if i == last else slice(0, -1)
            ts.append(seg.t[keep]); ys.append(seg.y[keep])
        else:
            sel = t_eval[(t_eval >= t0) & ((t_eval <= t1) if i == last else (t_eval < t1))]
            if sel.size == 0:
                continue
            ts.append(sel); ys.append(np.atleast_2d(np.asarray(seg.dense(sel)).T.reshape(sel.size, -1)))
        ms.append(np.full(len(ts[-1]), p))
    return np.concatenate(ts), np.concatenate(ys), np.concatenate(ms).astype(int)


def _step_facts(model, pieces):
    """The integrator's per-step facts (x, y, L_p, |dX/dt|, max |v_i|) for the samples of
    ``_samples(pieces, None)``, or None unless every piece has them (the compiled path) and
    they mean what the NumPy functions compute (the kernel evaluates the same functions of
    :mod:`armnav.terms.compose`; with speed limits its |dX/dt| and max |v_i| are those of the
    limited velocity, as here)."""
    if any(seg.facts is None for _, seg, _ in pieces):
        return None
    last = len(pieces) - 1
    return np.concatenate([seg.facts if i == last else seg.facts[:-1] for i, (_, seg, _) in enumerate(pieces)])


def _joint_speeds(model, phi, mode, t=None):
    """max_i |dphi_i/dt| from the right-hand side of the active mode at every row. (k,)."""
    return np.max(np.abs(_velocities(model, phi, mode, t)), axis=1)


def _velocities(model, phi, mode, t=None):
    return limited_velocity_many(joint_velocity_many(model, mode, phi, t), model.vmax)


def _peak_speeds(model, phi, mode, facts, t=None):
    """The peak |dq_i/dt| of the revolute joints (rad per unit time; nan without any) and of the
    prismatic ones (length per unit time; None without any), each in its own unit (MATH.md
    section 10): from the compiled path's per-step facts (each kind's max |v_i|, where the
    kernel evaluated the right-hand side anyway), else from the right-hand side at every row."""
    pr = model.prismatic
    turns = not pr.all()
    if facts is not None:
        return (float(np.max(facts[:, 4])) if turns else float("nan")), (float(np.max(facts[:, 5])) if pr.any()
                                                                          else None)
    if not pr.any():
        return float(np.max(_joint_speeds(model, phi, mode, t))), None
    v = np.abs(_velocities(model, phi, mode, t))
    return (float(np.max(v[:, ~pr])) if turns else float("nan")), float(np.max(v[:, pr]))


def _clearances(scenario, model, phi, t, where=False):
    """Per sample: the distance from the arm to the nearest obstacle boundary, min_ik (d_ik - r_k),
    and the margin to the nearest safety disk, min_ik (d_ik - r_k - safety_k) (> 0 iff all
    W_ik > 0), each obstacle where it is at that sample's time t (MATH.md section 11).
    phi (k, n), t (k,) -> (k,), (k,) [, and with ``where`` the link and obstacle (0-based) of
    the smallest margin, (k,), (k,)].
    """
    from ..integrators.kernels import clearances
    from ..core.clearance import centers_at
    clearances_many = clearances(model.joint_set)   # compiled for the model's joint types
    radius = np.array([ob.radius for ob in scenario.obstacles], float)
    centers = np.ascontiguousarray(centers_at(model, t))
    out = clearances_many(np.ascontiguousarray(phi, dtype=float), model.base, model.fixed, model.jt,
                          centers, radius, model.obstacle_radii - radius)
    return out if where else out[:2]


def obstacle_contact(scenario, model, t: float, phi, p: int, step=None) -> str | None:
    """Why a run with moving obstacles ended at (t, phi) in mode p, if an obstacle caught a
    link there: the clearance to its safety disk is down to the contact margin of
    :data:`armnav.terms.obstacles.CONTACT` (MATH.md section 11: an obstacle faster than the
    arm can escape), with which link, which obstacle and how much clearance was lost; None
    otherwise (the failure has another cause). ``step`` = (link, obstacle, dt), 0-based, is
    a fixed-step integrator's (rk4's) report that its next step of dt would cross that
    obstacle with that link: then the pair is reported at whatever clearance it has left."""
    from ..terms.obstacles import CONTACT
    if model.obstacle_motion is None or not model.m:
        return None
    from ..core.clearance import centers_at, distances
    if step is None:
        phi = np.asarray(phi, float).reshape(1, -1)
        _, safe, link, which = _clearances(scenario, model, phi, np.array([float(t)]), where=True)
        i, k = int(link[0]), int(which[0])
        after = float(safe[0])
    else:
        i, k, dt = step
        after = float(distances(model.chain.positions(np.asarray(phi, float)), centers_at(model, t)[0])[i, k])
        after -= float(model.obstacle_radii[k])
    reach_k = float(model.obstacle_radii[k])
    if step is None and not after <= 10.0 * CONTACT * reach_k:
        return None
    # the same link and obstacle at t = 0
    pts = model.chain.positions(model.phi0)
    d0 = float(distances(pts, centers_at(model, 0.0)[0])[i, k]) - reach_k
    values = dict(who=f"obstacles[{k}]", link=i + 1, t=float(t), p=p, before=d0, after=after, lost=d0 - after)
    if step is not None:
        return _message("failed_obstacle_step", dt=dt, **values)
    return _message("failed_obstacle", **values)


def _pair_name(kind: str, k: int, item: int, n: int, scenario, geometry) -> str:
    """The closest pair of a clearance, as the report names it: ``link 3 and obstacles[2]
    (polygon)``, ``links 2 and 5``, ``the end of link 4 and the workspace box``."""
    from ..core.closed_loop import geometry_name
    if kind == "disk":
        name = getattr(scenario.obstacles[k], "name", f"obstacles[{k}]")
        return f"link {item + 1} and {name if name.startswith('obstacles[') else f'obstacles[{k}]'} (disk)"
    if kind == "self":
        i, j = sorted(divmod(item, n))
        return f"links {i + 1} and {j + 1}"
    if kind == "workspace":
        return f"the end of link {item + 1} and the workspace box"
    return f"link {item + 1} and {geometry_name(kind, k, geometry)}"


def world_clearances(scenario, model, phi, t):
    """The clearance to every kind of thing at each sample: disks (d - radius), polygons and
    walls (the links' distance), the workspace box (each joint's distance inside) and the arm's
    own links (distance - 2 link radius), MATH.md sections 8 and 12. phi (k, n), t (k,) ->
    (gap (k,), safe (k,): the smallest of them, and less the safety the controller keeps;
    by_kind: per kind present, the smallest safe clearance over the run, {"between", "t",
    "clearance", "safe"}, ``between`` the closest pair named)."""
    from ..core.clearance import nearest_rows
    phi = np.asarray(phi, float)
    k = phi.shape[0]
    gap, safe = np.full(k, np.inf), np.full(k, np.inf)
    rows = []   # (kind, index, then per sample: gap, safe, where safe is smallest, the gap there)
    pts = model.chain.positions(phi) if model.m or model.geometry is not None else None
    if model.m:
        from ..core.clearance import centers_at, distances
        radius = np.array([ob.radius for ob in scenario.obstacles], float)
        d = np.stack([distances(pts[j], centers_at(model, t[j])[0]) for j in range(k)])   # (k, n, m)
        for o in range(model.m):
            rows.append(("disk", o, *nearest_rows(d[..., o] - radius[o], d[..., o] - model.obstacle_radii[o])))
    if model.geometry is not None:
        from ..core.clearance import geometry_nearest
        rows += geometry_nearest(pts, model.geometry)
    by_kind = {}
    for kind, o, g, sf, item, g_at in rows:
        gap, safe = np.minimum(gap, g), np.minimum(safe, sf)
        sample = int(np.argmin(sf))   # the table's first smallest safe: its first row, there its first place
        if kind not in by_kind or sf[sample] < by_kind[kind]["safe"]:
            by_kind[kind] = {"between": _pair_name(kind, o, int(item[sample]), model.n, scenario, model.geometry),
                             "t": float(t[sample]), "clearance": float(g_at[sample]), "safe": float(sf[sample])}
    return gap, safe, by_kind


def contact_tolerance(radii) -> float:
    """The clearance (to a safety disk, d - R) at or below which a link is in contact, not
    clear: CONTACT R for the smallest R = radius + safety (MATH.md section 8, "Contact")."""
    from ..terms.obstacles import CONTACT
    radii = np.asarray(radii, float)
    return float(CONTACT * np.min(radii)) if radii.size else 0.0


def clearance_bounds(eps, beta, radii, t, mode, lyap, safe, drift=None, geometry=None) -> list:
    """Per run of one mode in the samples, the clearance the floor of eq. (8') certifies at
    every instant of it, beside the smallest one measured at the samples: a list of
    ``{"mode", "t_start", "t_end", "bound", "measured"}`` (clearances to the safety disks,
    d - R). The bound is :func:`armnav.core.clearance.floor_clearance` of the largest L the mode can
    have had: its largest sample (dL/dt <= 0 between samples), with a moving obstacle each
    sample plus the next step's drift dL/dt|_q when that is positive (MATH.md section 8).
    With ``geometry`` (a Model's, MATH.md section 12) the bound is the smallest over the disks
    and every polygon, wall, the box and the self pairs
    (:func:`armnav.core.clearance.geometry_floor_clearance`), ``safe`` of every kind."""
    from ..core.clearance import floor_clearance, geometry_floor_clearance, mode_spans
    lyap, safe = np.asarray(lyap, float), np.asarray(safe, float)
    spans = mode_spans(mode)
    lmaxes = []
    for a, b in spans:
        top = lyap[a:b]
        if drift is not None and b - a > 1:
            top = top.copy()
            top[:-1] += np.maximum(0.0, np.asarray(drift, float)[a:b - 1])
        lmaxes.append(float(top.max()) if np.isfinite(top).all() else float("inf"))
    # every mode's geometric bound in one call (the same bits as one at a time)
    shapes = geometry_floor_clearance(eps, geometry, np.array(lmaxes)) if geometry is not None and spans else None
    out = []
    for s, ((a, b), lmax) in enumerate(zip(spans, lmaxes)):
        out.append({"mode": int(mode[a]), "t_start": float(t[a]), "t_end": float(t[b - 1]),
                    "bound": min(floor_clearance(eps, beta, radii, lmax),
                                 float(shapes[s]) if shapes is not None else np.inf),
                    "measured": float(safe[a:b].min())})
    return out


def _lyapunov_values(model, phi, mode, t=None):
    return lyapunov_many(model, mode, phi, t)


def _time_drift(model, t, phi, mode, dense=None, tol=None):
    """dL/dt|_q's share of L_p's change from sample j to j+1 and a bound on that quadrature's
    error, (k-1,) each, or None when L does not depend on t (MATH.md section 11: with a moving
    obstacle dL/dt = dL/dq . q' + dL/dt|_q, and only the first part is the controller's):
    :func:`time_drift` of L_p."""
    if model.time_breaks is None or len(t) < 2:
        return None
    return time_drift(lambda ts, ys, ms: lyapunov_many(model, ms, ys, ts), t, phi, mode, dense, tol)


DRIFT_DT = 1e-8   # relative step of dL/dt|_q's difference: small, as L ~ 1/W grows steep in t near a contact
DRIFT_MAX_PANELS = 64   # the finest subdivision of one step for the drift's quadrature


def time_drift(value, t, y, mode, dense=None, tol=None):
    """(drift, error): the integral of dL/dt|_q along the run from each sample to the next,
    (k-1,), and a bound on its quadrature error, (k-1,).

    Composite Simpson on the run's dense output q(t) (without ``dense``, the chord), with 2
    and 4 panels per step; the difference of the two bounds the error of the finer one (the
    Richardson estimate is a fifteenth of it), and a step whose difference exceeds ``tol``
    (k-1,) is halved again, down to DRIFT_MAX_PANELS panels. dL/dt|_q is a difference in t at
    fixed q that stays inside the step: the kernel ends its steps at a path's knots, where o'(t)
    jumps, so within a step L(q, t) is smooth in t, and a difference across a knot (or across
    two knots 1e-7 apart) would mix two pieces' velocities. ``value(ts, ys, modes)`` is L at
    the rows. L(t1, q1) - L(t0, q0) - drift is then the controller's part alone, which must not
    rise by more than the error bound allows."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    mode = np.asarray(mode)
    t0, t1 = t[:-1], t[1:]
    span = t1 - t0

    def rates(idx, ts, qs):
        lo, hi = np.repeat(t0[idx], ts.shape[1]), np.repeat(t1[idx], ts.shape[1])
        ts = ts.ravel()
        d = np.minimum(DRIFT_DT * np.maximum(1.0, np.abs(ts)), 0.25 * (hi - lo))
        a, b = np.maximum(ts - d, lo), np.minimum(ts + d, hi)
        ms = np.repeat(mode[:-1][idx], qs.shape[1])
        flat = qs.reshape(-1, y.shape[1])
        with np.errstate(invalid="ignore", divide="ignore"):
            r = (value(b, flat, ms) - value(a, flat, ms)) / (b - a)
        return np.where(b > a, r, 0.0).reshape(len(idx), -1)

    def simpson(idx, panels):
        u = np.linspace(0.0, 1.0, panels + 1)
        ts = t0[idx, None] + span[idx, None] * u[None, :]
        qs = np.empty((len(idx), panels + 1, y.shape[1]))
        qs[:, 0], qs[:, -1] = y[idx], y[idx + 1]
        inner = ts[:, 1:-1]
        if dense is not None:
            qs[:, 1:-1] = np.asarray(dense(inner.ravel()), float).reshape(len(idx), panels - 1, -1)
        else:
            qs[:, 1:-1] = y[idx, None] + u[None, 1:-1, None] * (y[idx + 1] - y[idx])[:, None, :]
        w = np.ones(panels + 1)
        w[1:-1:2], w[2:-1:2] = 4.0, 2.0
        return span[idx] / (3.0 * panels) * (rates(idx, ts, qs) @ w)

    idx = np.arange(len(t0))
    coarse = simpson(idx, 2)
    drift = simpson(idx, 4)
    err = np.abs(drift - coarse)
    panels = 4
    todo = idx if tol is None else idx[~(err <= np.asarray(tol, float))]
    while tol is not None and todo.size and panels < DRIFT_MAX_PANELS:
        panels *= 2
        finer = simpson(todo, panels)
        err[todo] = np.abs(finer - drift[todo])
        drift[todo] = finer
        todo = todo[~(err[todo] <= np.asarray(tol, float)[todo])]
    return drift, err


def _lyapunov_check(lyap, mode, rtol=0.0, noise=None, drift=None):
    """Largest rise of L between consecutive samples j, j+1 of the same mode, relative to L_j,
    among the rises that the integration does not explain: only a rise above rtol |L_j| +
    noise(j) counts (0.0 if none does). ``noise(j)`` (indices -> array) is the change of L the
    integrator's accepted local error can cause at step j+1 (:func:`_tolerance_noise`).
    ``drift`` (k-1,), with a moving obstacle, is the part of each change that the obstacle's
    motion makes at fixed q (:func:`_time_drift`): it is taken off, so that what is checked is
    dL/dt - dL/dt|_q <= 0; as ``(drift, error)`` the quadrature's error bound is allowed too.
    NaN when L (or the drift) is not finite somewhere: the check never passes on NaN."""
    lyap = np.asarray(lyap, float)
    drift_err = None
    if isinstance(drift, tuple):
        drift, drift_err = drift
    if not np.all(np.isfinite(lyap)) or (drift is not None and not np.all(np.isfinite(drift))):
        return float("nan")
    rise = lyap[1:] - lyap[:-1] if drift is None else lyap[1:] - lyap[:-1] - np.asarray(drift, float)
    if drift_err is not None:
        rise = rise - np.asarray(drift_err, float)
    j = np.flatnonzero(mode[1:] == mode[:-1])
    j = j[rise[j] > rtol * np.abs(lyap[j])]
    if j.size and noise is not None:
        j = j[rise[j] > rtol * np.abs(lyap[j]) + noise(j)]
    if j.size == 0:
        return 0.0
    return float(np.max(rise[j] / np.maximum(np.abs(lyap[j]), 1e-300)))


def _tolerance_noise(model, phi, mode, rtol, atol, t=None):
    """noise(j): how much L_p can rise from step j to j+1 by the local error the integrator
    accepted there, so that a smaller rise is no evidence against dL_p/dt <= 0.

    The step is accepted when the error e satisfies sum_i (e_i / sc_i)^2 <= n, with
    sc_i = atol + rtol max(|phi_j,i|, |phi_j+1,i|) (the RMS norm of Rodas and SciPy). Over that
    ellipsoid the first-order change g.e of L_p (g = grad L_p = -v / gain, eqs. 11-12) is largest
    at e* = sqrt(n) sc^2 g / |sc g|; noise is max |L_p(phi_j+1 +- e*) - L_p(phi_j+1)|, which
    holds the second-order part along e* too (near the target, where g -> 0 and L_p ~ 1e-23,
    that part is all there is). Evaluated only at the few steps that rose (O(n) each)."""
    def noise(j):
        y, p = phi[j + 1], mode[j + 1]
        tj = None if t is None else np.asarray(t, float)[j + 1]
        sc = atol + rtol * np.maximum(np.abs(phi[j]), np.abs(y))
        g = -joint_velocity_many(model, p, y, tj) / model.gain
        norm = np.sqrt(np.sum((sc * g) ** 2, axis=1))[:, None]
        n = y.shape[1]
        safe = np.where(norm > 0, norm, 1.0)
        e = np.where(norm > 0, np.sqrt(n) * sc * sc * g / safe, sc)
        lp = lyapunov_many(model, p, y, tj)
        return np.maximum(np.abs(lyapunov_many(model, p, y + e, tj) - lp),
                          np.abs(lyapunov_many(model, p, y - e, tj) - lp))
    return noise


SLOW_FACTOR = 10.0   # a mode whose peak end-effector speed stays below this x stall_speed is "slow"
LIMIT_FACTOR = 1e-3  # a joint speed limit that cuts the command below this fraction "holds it back"


def _mode_peak_speed(model, p, phi, mode, facts, t_stop) -> float:
    """The end effector's peak speed in mode p up to the stall (from the integrator's per-step
    facts when it has them, else from the right-hand side at up to 200 of the samples)."""
    from ..core.closed_loop import ModeDynamics
    sel = np.flatnonzero(mode == p)
    if facts is not None and len(facts) == len(mode):
        return float(np.max(facts[sel, 3])) if sel.size else 0.0
    if sel.size > 200:
        sel = sel[np.linspace(0, sel.size - 1, 200).astype(int)]
    dyn = ModeDynamics(model, p)
    return max((dyn.end_effector_speed(phi[k]) for k in sel), default=0.0)


def _stall_reason(model, p, x_end, phi_end, *, peak_speed=None, v_stall=None) -> str:
    """A likely cause of a stall, for the message: the target (every L_p vanishes there), an
    arm that is slow rather than stuck (a tight joint speed limit, or units that make every
    speed small against ``stall_speed``), a joint at its limit, or a local minimum of L_p."""
    from ..core.closed_loop import constraint_name
    from ..core.lyapunov import joint_margins, joint_velocity
    from ..core.speed_limit import speed_scale
    if p <= model.h and target_gap(model, x_end) <= 0 and model.attractor == "target":
        return _message("stall_target")
    phi_end = np.asarray(phi_end, float)
    if model.vmax is not None:
        v = joint_velocity(model, p, phi_end)
        s, a = speed_scale(v, model.vmax)
        if a >= 0 and s < LIMIT_FACTOR:
            return _message("stall_held_back", joint=a + 1, asked=abs(v[a]), limit=model.vmax[a],
                            unit="length/s" if model.prismatic[a] else "rad/s",
                            key="max_length_speed" if model.prismatic[a] else "max_joint_speed")
    if peak_speed is not None and v_stall is not None and peak_speed < SLOW_FACTOR * v_stall:
        return _message("stall_slow", peak=peak_speed, p=p, v_stall=v_stall)
    s = joint_margins(model, phi_end)
    k = int(np.argmin(s))
    if s[k] < 0.05:
        joint, name = constraint_name(k, model)
        return _message("stall_joint_limit", joint=joint, name=name, margin=s[k])
    if peak_speed is None:
        return _message("stall_local_minimum_bare", p=p)
    return _message("stall_local_minimum", p=p, peak=peak_speed)


def _nonfinite(t, phi, lyap, x) -> str | None:
    """A message if the state, L_p or the end effector is not finite anywhere (float64
    overflow), else None: such a run is ``failed``, never reached, stalled or timed out."""
    ok = np.isfinite(phi).all(axis=1) & np.isfinite(lyap)
    if ok.all() and np.isfinite(x).all():
        return None
    k = int(np.argmin(ok)) if not ok.all() else 0
    return _message("failed_nonfinite", t=t[k])


def failed_result(scenario, method: str, message: str, error: str | None = None) -> Result:
    """The Result of a run that raised before it could finish: status ``failed`` with the
    message, one sample at t = 0 (the initial state). :func:`armnav.simulate_many` puts it in
    the run's place, so one bad run does not sink a batch."""
    from .model import Model
    model = Model.from_scenario(scenario)
    phi = model.phi0[None, :].copy()
    x = model.chain.positions(phi)[:, -1, :]
    mode = np.ones(1, int)
    with np.errstate(all="ignore"):
        lyap = _lyapunov_values(model, phi, mode)
    margin = _margins_all(model, phi)
    from types import SimpleNamespace
    seg = SimpleNamespace(t=np.zeros(1), y=phi, dense=lambda t, _y=phi[0]: _y.copy())
    return Result(scenario=scenario, status=Status.FAILED, message=message, t=np.zeros(1), angles=phi,
                  end_effector=x, mode=mode, lyapunov=lyap, margin=margin, switch_times=[], time_to_target=None,
                  min_margin=float(margin[0]), domain_kept=bool(margin[0] > 0), lyapunov_nonincreasing=True,
                  lyapunov_max_rise=0.0, lyapunov_tolerance=0.0, method=method, nfev=0,
                  dense=DenseOutput([(1, seg, 0.0)]), error=error)


def assemble(scenario, model, rule, method, pieces, t_eval, switch_times, entries, *, stall, failure,
             nfev, njev, v_stall, lyapunov_rtol, tolerances=None) -> Result:
    t, phi, mode = _samples(pieces, t_eval)
    base = model.base
    facts = _step_facts(model, pieces)
    timed = model.time_breaks is not None   # L_p depends on t (a moving obstacle)
    if facts is not None and t_eval is None:
        x, lyap = np.ascontiguousarray(facts[:, :2]), facts[:, 2].copy()
    else:
        x = model.chain.positions(phi)[:, -1, :]
        lyap = _lyapunov_values(model, phi, mode, t if timed else None)
    margin = _margins_all(model, phi)
    # the proof checks run on the integrator's own steps, whatever t_eval asked for
    t_nat, phi_nat, mode_nat = _samples(pieces, None) if t_eval is not None else (t, phi, mode)
    if t_eval is None:
        lyap_nat = lyap
    else:
        lyap_nat = facts[:, 2] if facts is not None else _lyapunov_values(model, phi_nat, mode_nat,
                                                                          t_nat if timed else None)
    margin_nat = _margins_all(model, phi_nat) if t_eval is not None else margin
    rtol, atol = tolerances if tolerances is not None else (0.0, 0.0)
    t_at = t_nat if timed else None
    # the drift's quadrature refined until its error is a tenth of what the check tolerates
    drift = _time_drift(model, t_nat, phi_nat, mode_nat, DenseOutput(pieces), 0.1 * lyapunov_rtol * np.abs(lyap_nat[:-1]))
    rise = _lyapunov_check(lyap_nat, mode_nat, lyapunov_rtol,
                           None if tolerances is None else _tolerance_noise(model, phi_nat, mode_nat, rtol, atol,
                                                                            t_at),
                           drift)
    min_margin = float(min(np.min(margin_nat), np.min(margin) if margin.size else np.inf))
    domain_kept = min_margin > 0
    peak_speed, peak_length_speed = _peak_speeds(model, phi_nat, mode_nat, facts, t_at)
    clearance, min_clearance, clearance_kept, bounds = None, None, True, None
    if model.m:
        clearance, safe = _clearances(scenario, model, phi, t)
        gap_nat, safe_nat = _clearances(scenario, model, phi_nat, t_nat) if t_eval is not None else (clearance, safe)
        min_clearance = float(min(np.min(gap_nat), np.min(clearance) if clearance.size else np.inf))
        min_safe = float(min(np.min(safe_nat), np.min(safe) if safe.size else np.inf))
        clearance_kept = min_safe > contact_tolerance(model.obstacle_radii)
        bounds = clearance_bounds(model.math.floor(model), model.obstacle_beta, model.obstacle_radii, t_nat,
                                  mode_nat, lyap_nat, safe_nat, None if drift is None else drift[0] + drift[1])
    closest, by_kind = None, None
    if model.geometry is not None:   # every kind (MATH.md section 12), the closest pair named
        gap, safe_all, kinds = world_clearances(scenario, model, phi, t)
        safe_nat_all = safe_all
        if t_eval is not None:
            _, safe_nat_all, kinds_nat = world_clearances(scenario, model, phi_nat, t_nat)
            safe_all = np.concatenate([safe_all, safe_nat_all])
            for kind, e in kinds_nat.items():
                if e["safe"] < kinds[kind]["safe"]:
                    kinds[kind] = e
        # what the floor of eq. (8') certifies per mode, every kind (MATH.md section 12)
        bounds = clearance_bounds(model.math.floor(model), model.obstacle_beta, model.obstacle_radii, t_nat,
                                  mode_nat, lyap_nat, safe_nat_all, None if drift is None else drift[0] + drift[1],
                                  geometry=model.geometry)
        clearance = gap
        min_clearance = float(min(np.min(gap), min(e["clearance"] for e in kinds.values())))
        min_safe = float(np.min(safe_all))
        tol = max(contact_tolerance(model.obstacle_radii), CONTACT * model.geometry.range)
        clearance_kept = min_safe > tol
        by_kind = kinds
        nearest = min(kinds, key=lambda kind: kinds[kind]["safe"])
        closest = {"kind": nearest, **kinds[nearest]}
    h = model.h
    t_end = float(t_nat[-1])
    x_end = facts[-1, :2].copy() if facts is not None else model.chain.positions(phi_nat[-1])[-1]
    p_end = int(mode_nat[-1])
    ttt = min(entries) if entries else None
    stall_info = None
    if failure is None:
        failure = _nonfinite(t_nat, phi_nat, lyap_nat, x)
    if failure is not None:
        status, message = Status.FAILED, failure
    elif stall is not None:
        t_s, p, gap = stall
        status = Status.STALLED
        c = model.centers[p - 1]
        name = landmark_label(scenario, p) if p <= h else None
        where = f"landmark {name} at ({c[0]:g}, {c[1]:g})" if p <= h else f"the target at ({c[0]:g}, {c[1]:g})"
        need = rule.describe(p, name) if p <= h else "entering the target disk"
        dist = float(np.hypot(*(x_end - c)))
        message = _message("stalled", p=p, t_stall=t_s, x=x_end[0], y=x_end[1], gap=gap, need=need,
                           where=where, dist=dist)
        peak = _mode_peak_speed(model, p, phi_nat, mode_nat, facts, t_s)
        why = _stall_reason(model, p, x_end, phi_nat[-1], peak_speed=peak, v_stall=v_stall)
        if why:
            message += f" ({why})"
        stall_info = {"mode": p, "t": float(t_s), "gap": float(gap), "distance": dist,
                      "landmark": p if p <= h else None, "speed_threshold": float(v_stall), "reason": why}
    else:
        inside = target_gap(model, x_end) <= 0
        d_t = float(np.hypot(*(x_end - model.target)))
        if p_end == h + 1 and inside:
            status = Status.REACHED
            via = f"through all {h} landmarks" if h else "(no landmarks)"
            message = _message("reached", via=via, t_in=ttt, dist=d_t, t_end=t_end)
        else:
            status = Status.TIMEOUT
            if p_end == h + 1:
                message = _message("timeout_target", t_end=t_end, p=p_end, gap=target_gap(model, x_end))
            else:
                c = model.centers[p_end - 1]
                name = landmark_label(scenario, p_end)
                message = _message("timeout_landmark", t_end=t_end, p=p_end, gap=rule.gap(p_end, x_end),
                                   need=rule.describe(p_end, name), name=name, cx=c[0], cy=c[1])
    ok = rise <= lyapunov_rtol
    if not ok:
        message += _message("rk4_lyapunov" if method == "rk4" else "bug_lyapunov", rise=rise)
    if not domain_kept:
        message += _message("bug_domain", margin=min_margin)
    if not clearance_kept:
        tol = contact_tolerance(model.obstacle_radii)
        if closest is not None:
            tol = max(tol, CONTACT * model.geometry.range)
        message += _message("contact_clearance", clearance=min_safe, tol=tol)
    return Result(scenario=scenario, status=status, message=message, t=t, angles=phi, end_effector=x,
                  mode=mode, lyapunov=lyap, margin=margin, switch_times=list(map(float, switch_times)),
                  time_to_target=ttt, min_margin=min_margin, domain_kept=domain_kept,
                  lyapunov_nonincreasing=ok, lyapunov_max_rise=rise, lyapunov_tolerance=lyapunov_rtol,
                  method=method, nfev=nfev, njev=njev, stall=stall_info, dense=DenseOutput(pieces),
                  max_joint_speed=peak_speed, max_length_speed=peak_length_speed, clearance=clearance,
                  min_clearance=min_clearance, clearance_kept=clearance_kept, clearance_bounds=bounds,
                  clearance_closest=closest, clearance_by_kind=by_kind)
