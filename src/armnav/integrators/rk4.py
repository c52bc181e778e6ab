"""The paper's method: classical fixed-step RK4 (Sec. VI), with exact event location.

Events are found on the cubic Hermite interpolant of each step (brentq), and the step is
cut there. RK4 never steps out of the domain D: if any stage or step lands where some
S_k <= 0, or a link touches a polygon, a wall or (with self-collision) another link, or a
joint leaves the workspace box, it raises :class:`~armnav.support.errors.DomainError` saying
where, instead of returning a trajectory that crossed a limit. Nor does a step jump over an
obstacle, a wall, a polygon's corner, another link of the arm (or another arm) with both ends
clear: a straight-move bound certifies the step (``problem.jumped``, MATH.md sections 8 and
12), else halves of its dense output, each midpoint in D, down to 1/2^JUMP_DEPTH of a step.

A step that would cross a *moving* obstacle is not an error of the scenario but possibly the
obstacle outrunning the arm (MATH.md section 11): the segment then ends at the last step that
stays clear, unsuccessful, with ``contact`` naming the link and the obstacle, and the run ends
``failed`` saying so (as the other integrators' contact does).
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import brentq

from ..support.errors import DomainError
from ..support.status import message as status_message
from .base import Segment
from ..support.signal_guard import checkpoint


def rk4_step(fun, t, y, h, check=None):
    """One classical RK4 step; ``check(y)`` is called on every stage state."""
    k1 = fun(t, y)
    y2 = y + 0.5 * h * k1
    if check: check(t + 0.5 * h, y2)
    k2 = fun(t + 0.5 * h, y2)
    y3 = y + 0.5 * h * k2
    if check: check(t + 0.5 * h, y3)
    k3 = fun(t + 0.5 * h, y3)
    y4 = y + h * k3
    if check: check(t + h, y4)
    k4 = fun(t + h, y4)
    y_new = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    if check: check(t + h, y_new)
    return y_new, k1


def _hermite(t0, y0, f0, t1, y1, f1):
    h = t1 - t0

    def at(t):
        s = (np.asarray(t, float) - t0) / h
        s = s[..., None] if np.ndim(s) else s
        h00 = 2 * s**3 - 3 * s**2 + 1
        h10 = s**3 - 2 * s**2 + s
        h01 = -2 * s**3 + 3 * s**2
        h11 = s**3 - s**2
        return h00 * y0 + h10 * h * f0 + h01 * y1 + h11 * h * f1
    return at


class _Dense:
    """Piecewise cubic Hermite dense output over the RK4 steps."""

    def __init__(self, ts, ys, fs):
        self.ts, self.ys, self.fs = np.asarray(ts), np.asarray(ys), np.asarray(fs)

    def __call__(self, t):
        t_arr = np.atleast_1d(np.asarray(t, float))
        if len(self.ts) < 2:   # a segment that ended before its first step
            out = np.repeat(self.ys[:1], len(t_arr), axis=0)
            return out[0] if np.ndim(t) == 0 else out.T
        i = np.clip(np.searchsorted(self.ts, t_arr, side="right") - 1, 0, len(self.ts) - 2)
        out = np.empty((len(t_arr), self.ys.shape[1]))
        for j, (k, tj) in enumerate(zip(i, t_arr)):
            out[j] = _hermite(self.ts[k], self.ys[k], self.fs[k], self.ts[k + 1], self.ys[k + 1],
                              self.fs[k + 1])(tj)
        return out[0] if np.ndim(t) == 0 else out.T


class _Caught(Exception):
    """A stage or step at time t would cross a moving obstacle (``outside``, a dynamics.Outside)."""

    def __init__(self, t, outside):
        super().__init__(t, outside)
        self.t, self.outside = t, outside


JUMP_DEPTH = 8   # halvings of a step that the check that no obstacle was jumped over may take


def supports(scenario) -> str | None:
    """Everything a valid scenario can hold (given ``dt``)."""
    return None


def integrate(problem, t0, y0, t_end, events, options) -> Segment:
    dt = options["dt"]

    def refuse(t, bad):
        if bad is None:
            return
        if bad.contact is not None:   # a moving obstacle: the run ends, and says so (not an error)
            raise _Caught(float(t), bad)
        raise DomainError(f"rk4 with dt = {dt:g} would {bad.what} at t = {t:.6g}{bad.why}; use a smaller `dt` "
                          f"or method = \"auto\"", t=float(t), joint=bad.joint, constraint=bad.constraint)

    def check(t, y):
        refuse(t, problem.outside(y, t))

    def cleared(path, t0, y0, t1, y1, depth=0):
        """The dense output from t0 to t1 clear of every obstacle (and arm): certified by the
        straight-move bound (``problem.jumped``), else by halves of it, each midpoint in D."""
        bad = problem.jumped(y0, t0, y1, t1)
        if bad is None:
            return
        if depth == JUMP_DEPTH:   # still not certified on 1/2^JUMP_DEPTH of a step: too large a step
            refuse(t1, bad)
        tm = 0.5 * (t0 + t1)
        ym = path(tm)
        refuse(tm, problem.outside(ym, tm))
        cleared(path, t0, y0, tm, ym, depth + 1)
        cleared(path, tm, ym, t1, y1, depth + 1)

    def step(t, y, t1):
        """RK4 from (t, y) to t1, every stage in D and no obstacle jumped over between the ends:
        (y1, f(t, y), f(t1, y1), the step's Hermite interpolant)."""
        y1, f0 = rk4_step(problem.fun, t, y, t1 - t, check)
        f1 = problem.fun(t1, y1)
        interp = _hermite(t, y, f0, t1, y1, f1)
        cleared(interp, t, y, t1, y1)
        return y1, f0, f1, interp

    y = np.asarray(y0, float)
    t = float(t0)
    ts, ys, fs = [t], [y.copy()], [problem.fun(t, y)]
    g_prev = [ev.value(problem, y, t) for ev in events]
    event_times: list[list[float]] = [[] for _ in events]
    stopped = None
    deadline = options.get("deadline")
    # steps land on the global grid k*dt, so a run cut by switches keeps the paper's grid
    while t < t_end and stopped is None:
        checkpoint()   # between steps (each runs compiled code): a Ctrl-C acts here
        if deadline is not None and len(ts) > 1 and time.perf_counter() >= deadline:
            return Segment(t=np.array(ts), y=np.array(ys), dense=_Dense(ts, ys, fs), event_times=event_times,
                           nfev=problem.nfev, success=False, message=status_message("why_out_of_time", t=t))
        t_next = min(t_end, (np.floor(t / dt + 1e-9) + 1) * dt)
        if t_next - t < 1e-12 * max(1.0, abs(t)):
            t_next = min(t_end, t_next + dt)
        try:
            y_new, f0, f1, interp = step(t, y, t_next)
            g_new = [ev.value(problem, y_new, t_next) for ev in events]
            first = None
            for i, ev in enumerate(events):
                a, b = g_prev[i], g_new[i]
                if not a > 0 >= b:   # every event is a downward crossing
                    continue
                te = brentq(lambda s: ev.value(problem, interp(s), s), t, t_next, xtol=1e-14,
                            rtol=4 * np.finfo(float).eps)
                if ev.terminal:
                    if first is None or te < first[1]:
                        first = (i, te)
                else:
                    event_times[i].append(te)
            if first is not None:
                i, te = first
                event_times[i].append(te)
                event_times = [[x for x in ts_ if x <= te] for ts_ in event_times]
                y_e, _, f1, _ = step(t, y, te) if te > t else (y, None, problem.fun(te, y), None)
                t_next, y_new = te, y_e
                stopped = i
        except _Caught as caught:
            # the last step that stays clear ends the segment: the driver reports the contact
            return Segment(t=np.array(ts), y=np.array(ys), dense=_Dense(ts, ys, fs),
                           event_times=[[x for x in ts_ if x <= t] for ts_ in event_times], nfev=problem.nfev,
                           success=False, contact=caught.outside.contact,
                           message=status_message("why_rk4_obstacle", dt=dt, what=caught.outside.what, t=caught.t))
        t, y = t_next, y_new
        ts.append(t); ys.append(y.copy()); fs.append(f1)
        g_prev = g_new
    return Segment(t=np.array(ts), y=np.array(ys), dense=_Dense(ts, ys, fs), event_times=event_times,
                   stopped_by=stopped, nfev=problem.nfev, success=True, message="")
