"""The compiled integrator: Rodas4 in numba (``_rodas_kernel``), behind the usual contract.

``integrate(problem, t0, y0, t_end, events, options) -> Segment``, like the SciPy adapter,
but the right-hand side, its Jacobian and the events are computed by the kernel from the
model's arrays (the same functions of :mod:`armnav.terms.compose` the NumPy path calls):
the typed events (:mod:`.base`) map onto its three slots (stall, domain, goal gap). It
implements every term of :data:`armnav.terms.TERMS` (joint limits, obstacles), both
attractors and the joint speed limits (``max_joint_speed``); :func:`supports` is the one
check of what it does not: ``auto`` uses it only for scenarios it supports.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..support.signal_guard import checkpoint, held_signals
from ..support.status import message as status_message
from .base import DiskGap, Domain, KernelCall, KernelInputs, Segment, Stall

# the scenario fields the kernel implements; any other field must be unset (None or empty)
_KNOWN = {
    "Scenario": {"arm", "landmarks", "target", "control", "simulation", "obstacles", "polygons", "walls",
                 "workspace"},
    "Arm": {"base", "lengths", "initial_angles", "link1_limit", "joint_max", "joint_types", "length_limits",
            "angle_limits", "self_collision", "link_radius"},
    "Control": {"xi", "gain", "tau", "switching", "max_joint_speed", "attractor", "max_length_speed",
                "timing"},
}
MAX_STEPS = 1_000_000


def supports(scenario) -> str | None:
    """None if the compiled path implements everything the scenario uses, else why not."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return "numba is not installed"
    parts = {"Scenario": scenario, "Arm": scenario.arm, "Control": scenario.control}
    for kind, obj in parts.items():
        for f in dataclasses.fields(obj):
            if f.name in _KNOWN[kind]:
                continue
            v = getattr(obj, f.name)
            if v is not None and not (isinstance(v, (tuple, list, dict)) and len(v) == 0):
                return f"the compiled path does not implement `{kind.lower()}.{f.name}`"
    return None


class RodasDense:
    """Dense output of a compiled segment: per step, y_j + s A1 + s^2 A2 + s^3 A3."""

    def __init__(self, ts, ys, hs, coef):
        self.ts, self.ys, self.hs, self.coef = ts, ys, hs, coef

    def __call__(self, t):
        t_arr = np.atleast_1d(np.asarray(t, float))
        if self.hs.size == 0:
            out = np.broadcast_to(self.ys[0], (t_arr.size, self.ys.shape[1])).copy()
        else:
            j = np.clip(np.searchsorted(self.ts, t_arr, side="right") - 1, 0, self.hs.size - 1)
            s = ((t_arr - self.ts[j]) / self.hs[j])[:, None]
            c = self.coef[j]
            out = self.ys[j] + s * (c[:, 0] + s * (c[:, 1] + s * c[:, 2]))
        return out[0] if np.ndim(t) == 0 else out.T


from ..terms.compose import mode_params  # noqa: E402  (the packed scalars of a mode)


def slots(events, kinds):
    """Map the typed events onto the kernel's (stall, domain, goal) slots: kinds are the event
    types of each slot. -> (where, active, terminal): the event index of each slot (-1 if
    none), which slots are watched and which end the run."""
    where = [-1, -1, -1]
    ends = [False, False, False]
    for i, ev in enumerate(events):
        k = kinds.index(type(ev)) if type(ev) in kinds else -1
        if k < 0 or where[k] >= 0:
            raise NotImplementedError(f"the compiled integrator takes one event of each kind, got {events!r}")
        where[k] = i
        ends[k] = bool(ev.terminal)
    return where, np.array([k >= 0 for k in where], np.bool_), np.array(ends, np.bool_)


def _decode(events):
    """One arm's events in the kernel's slots, and its goal array (the disk, the stall speed)."""
    where, active, terminal = slots(events, (Stall, Domain, DiskGap))
    goal = np.zeros(5)
    for ev in events:
        if isinstance(ev, Stall):
            goal[4] = ev.v_stall
        elif isinstance(ev, DiskGap):
            goal[:4] = ev.cx, ev.cy, ev.r, ev.sign
    stall = events[where[0]] if where[0] >= 0 else None
    if stall is not None and (where[2] < 0 or stall.goal != events[where[2]]):
        raise NotImplementedError("the compiled stall event needs its goal as the mode's gap event")
    return where, active, terminal, goal


def one_arm_inputs(model, p, events) -> KernelCall:
    """The :class:`~armnav.integrators.base.KernelCall` of one arm's mode p
    (``Model.kernel_inputs``: what :meth:`~armnav.integrators.base.Problem.kernel_inputs` of a
    one-arm problem returns)."""
    k = model.kernel
    where, active, terminal, goal = _decode(events)
    # O(n) structured solve for long all-revolute arms, while every active term's Hessian is
    # diagonal; any other chain (a prismatic joint) is solved densely
    structured = model.n > k.DENSE_MAX and model.structured_ok
    vmax = np.zeros(0) if model.vmax is None else np.ascontiguousarray(model.vmax, dtype=float)
    tp, toff = model.term_params
    inputs = KernelInputs(mode_params(model, p), goal, model.fixed, model.jt, tp, toff, model.gain, vmax, active,
                          terminal)
    return KernelCall(k, where, inputs, structured, model.n, timing(model.time_breaks))


def timing(breaks):
    """The kernel's (dfdt, tstops): a term that depends on t (a moving obstacle) turns on
    Rodas4's df/dt part, and steps end at its knots; (False, None) for a time-invariant run,
    whose kernel is compiled without any of that (its own specialization)."""
    return (False, None) if breaks is None else (True, np.ascontiguousarray(breaks, dtype=float))


CHUNK_SECONDS = 0.05   # wall clock per kernel call: how soon Ctrl-C and a deadline act
FIRST_CHUNK = 20_000   # steps of the first kernel call, divided by n (then sized by the clock)
MIN_CHUNK = 16


def integrate(problem, t0, y0, t_end, events, options) -> Segment:
    """Run the kernel in chunks of steps, each resumed exactly where the last one stopped (the
    kernel's MAX_STEPS status; bit-identical to one call), so that between chunks signals are
    handled (:mod:`.signal_guard`) and ``options["deadline"]`` (time.perf_counter, set by
    simulate from ``max_wall_s``) is checked. ``options["chunk_steps"]`` fixes the steps per
    chunk (tests use it to show the resume is exact); else chunks are sized by the clock."""
    # every problem packs its own inputs (base.Problem.kernel_inputs): one arm's model, or the composite
    k, where, inputs, structured, n, timing = problem.kernel_inputs(events)
    y0 = np.ascontiguousarray(y0, dtype=float)
    deadline = options.get("deadline")
    fixed_chunk = options.get("chunk_steps")
    chunk = max(MIN_CHUNK, FIRST_CHUNK // n) if fixed_chunk is None else max(1, int(fixed_chunk))
    parts = []
    t, y, h, steps, nfev, njev = float(t0), y0, 0.0, 0, 0, 0
    message = ""
    while True:
        args = (inputs, t, y, float(t_end), float(options["rtol"]), float(options["atol"]), structured,
                min(chunk, MAX_STEPS - steps), h) + timing
        began = time.perf_counter()
        with held_signals():  # also while numba loads or compiles it: llvmlite's callbacks swallow signals
            out = k.run_mode(*args)
        checkpoint()   # between chunks: a Ctrl-C acts here
        status, h = out.status, out.h_last
        parts.append(out)
        nfev += int(out.nfev)
        njev += int(out.njev)
        steps += len(out.hs)
        if status != k.STATUS_MAX_STEPS or steps >= MAX_STEPS:
            break
        now = time.perf_counter()
        if deadline is not None and now >= deadline:
            status = -1
            message = status_message("why_out_of_time", t=out.ts[-1])
            break
        if fixed_chunk is None:  # about CHUNK_SECONDS per call on this machine
            chunk = int(min(max(MIN_CHUNK, chunk * CHUNK_SECONDS / max(now - began, 1e-6)), 4 * chunk, MAX_STEPS))
        t, y = float(out.ts[-1]), np.ascontiguousarray(out.ys[-1])
    ts, ys, hs, coef, ev_t, ev_i, facts = _join(parts)
    stopped = int(parts[-1].stopped)
    event_times = [[] for _ in events]
    for te, e in zip(ev_t.tolist(), ev_i.tolist()):
        event_times[where[e]].append(te)
    if status == k.STATUS_MAX_STEPS:
        message = status_message("why_max_steps", max_steps=MAX_STEPS, t=ts[-1])
    elif status == k.STATUS_STEP_TOO_SMALL:
        message = status_message("why_step_vanished", t=ts[-1])
    elif status == k.STATUS_NONFINITE:
        message = status_message("why_nonfinite", t=ts[-1])
    return Segment(t=ts, y=ys, dense=RodasDense(ts, ys, hs, coef), event_times=event_times,
                   stopped_by=None if stopped < 0 else where[stopped], nfev=nfev, njev=njev,
                   success=status == k.STATUS_OK, message=message, facts=facts)


def _join(parts):
    """The chunks (``KernelRun`` records) as one segment's arrays: each chunk after the first
    starts at the last sample of the one before (dropped)."""
    if len(parts) == 1:
        p = parts[0]
        return p.ts, p.ys, p.hs, p.coef, p.ev_t, p.ev_i, p.facts
    pick = (lambda i, a: a if i == 0 else a[1:])
    ts = np.concatenate([pick(i, p.ts) for i, p in enumerate(parts)])
    ys = np.concatenate([pick(i, p.ys) for i, p in enumerate(parts)])
    facts = np.concatenate([pick(i, p.facts) for i, p in enumerate(parts)])
    hs = np.concatenate([p.hs for p in parts])
    coef = np.concatenate([p.coef for p in parts])
    ev_t = np.concatenate([p.ev_t for p in parts])
    ev_i = np.concatenate([p.ev_i for p in parts])
    return ts, ys, hs, coef, ev_t, ev_i, facts
