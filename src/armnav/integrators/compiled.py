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

import numpy as np

from .base import DiskGap, Domain, Segment, Stall

# the scenario fields the kernel implements; any other field must be unset (None or empty)
_KNOWN = {
    "Scenario": {"arm", "landmarks", "target", "control", "simulation", "obstacles"},
    "Arm": {"base", "lengths", "initial_angles", "link1_limit", "joint_max"},
    "Control": {"xi", "gain", "tau", "switching", "max_joint_speed", "attractor"},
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


def kernel_cached(src: str | None = None) -> bool:
    """Whether numba's on-disk cache holds the current kernel (else the next run compiles it,
    ~15 s). A guess from the cache index files beside the source; True when unsure."""
    import glob
    import os
    from importlib.util import find_spec
    if os.environ.get("NUMBA_CACHE_DIR") or os.environ.get("NUMBA_DISABLE_JIT"):
        return True
    src = src or find_spec(f"{__package__}._rodas_kernel").origin
    index = glob.glob(os.path.join(os.path.dirname(src), "__pycache__", "_rodas_kernel.run_mode-*.nbi"))
    return any(os.path.getmtime(p) >= os.path.getmtime(src) for p in index)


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


def _decode(events):
    """Map the typed events onto the kernel's (stall, domain, goal) slots."""
    slot = {Stall: 0, Domain: 1, DiskGap: 2}
    where = [-1, -1, -1]
    active = np.zeros(3, np.bool_)
    terminal = np.zeros(3, np.bool_)
    goal = np.zeros(5)
    for i, ev in enumerate(events):
        k = slot.get(type(ev))
        if k is None or where[k] >= 0:
            raise NotImplementedError(f"the compiled integrator takes one event of each kind, got {events!r}")
        where[k] = i
        active[k] = True
        terminal[k] = ev.terminal
        if isinstance(ev, Stall):
            goal[4] = ev.v_stall
        elif isinstance(ev, DiskGap):
            goal[:4] = ev.cx, ev.cy, ev.r, ev.sign
    stall = events[where[0]] if where[0] >= 0 else None
    if stall is not None and (where[2] < 0 or stall.goal != events[where[2]]):
        raise NotImplementedError("the compiled stall event needs its goal as the mode's gap event")
    return where, active, terminal, goal


def integrate(problem, t0, y0, t_end, events, options) -> Segment:
    model = problem.model
    k = model.kernel
    where, active, terminal, goal = _decode(events)
    y0 = np.ascontiguousarray(y0, dtype=float)
    # O(n) structured solve for long arms, while every active term's Hessian is diagonal
    structured = model.n > k.DENSE_MAX and model.structured_ok
    vmax = np.zeros(0) if model.vmax is None else np.ascontiguousarray(model.vmax, dtype=float)
    tp, toff = model.term_params
    ts, ys, hs, coef, ev_t, ev_i, stopped, nfev, njev, status, _, facts = k.run_mode(
        mode_params(model, problem.p), goal, model.lengths, tp, toff, model.gain, vmax,
        active, terminal, float(t0), y0, float(t_end), float(options["rtol"]), float(options["atol"]),
        structured, MAX_STEPS, 0.0)
    event_times = [[] for _ in events]
    for te, e in zip(ev_t.tolist(), ev_i.tolist()):
        event_times[where[e]].append(te)
    message = ""
    if status == k.STATUS_MAX_STEPS:
        message = f"more than {MAX_STEPS} steps in one mode; loosen `rtol`"
    elif status == k.STATUS_STEP_TOO_SMALL:
        message = f"the step size fell below 1e-14 at t = {ts[-1]:.6g}; loosen `rtol` / `atol`"
    return Segment(t=ts, y=ys, dense=RodasDense(ts, ys, hs, coef), event_times=event_times,
                   stopped_by=None if stopped < 0 else where[stopped], nfev=int(nfev), njev=int(njev),
                   success=status == k.STATUS_OK, message=message, facts=facts)
