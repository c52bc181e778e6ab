"""The one driver: modes, switches, stalls and the proof checks, around any integrator.

``simulate`` integrates one mode at a time. Each mode's segment ends at the first of:
the switch event of the rule (mode p <= h), a stall (the end effector has stopped short
of what the mode needs), or ``t_final``. Switch instants are located by root-finding.
A run that has reached the target, or is still moving, goes on to ``t_final``; only a
stall ends it early.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import replace as _replace

import numpy as np

from ..core.closed_loop import ModeDynamics
from ..core.speed_limit import stall_speed
from ..support.errors import OrderingWarning
from ..support.signal_guard import checkpoint, held_signals
from ..integrators import DiskGap, Domain, Stall, get_integrator, resolve_method
from .model import Model
from .outcome import assemble, obstacle_contact
from .result import Result
from .options import _check_t_eval, _options, _short  # noqa: F401  (re-exported)
from .scale import check_scale as _check_scale
from ..scenario.arms import ArmsScenario
from ..scenario.schema import Scenario
from ..support.status import message as status_message
from ..core.switching import RULES, target_disk, target_gap

LYAPUNOV_RTOL = 1e-6   # allowed relative rise of L_p between samples (integration error)


def simulate(scenario: Scenario, *, t_eval=None, method: str | None = None, rtol: float | None = None,
             atol: float | None = None, dt: float | None = None, t_final: float | None = None,
             progress=False, max_wall_s: float | None = None, terms=None) -> Result:
    """Run a scenario: the switched controller from the start pose to ``t_final``.

    Integrates one mode at a time, locating every switch exactly (event root-finding), and
    checks the proof along the way (L_p non-increasing within each mode, every margin S_k > 0).
    The outcome is ``result.status``, not an exception: a stall or a timeout is a result.

    Parameters
    ----------
    scenario : Scenario
        What to run.
    t_eval : array_like of float, optional
        Times at which to sample the result exactly (from dense output), increasing, within
        [0, t_final]. By default, the integrator's own steps. A stalled run, which ends early,
        holds only the samples up to where it ended.
    method : str, optional
        Overrides ``[simulation] method``: ``"auto"``, ``"compiled"``, ``"scipy"`` or ``"rk4"``.
    rtol : float, optional
        Overrides ``[simulation] rtol`` (default 1e-8), the relative error tolerance; within
        [100 eps, 1).
    atol : float, optional
        Overrides ``[simulation] atol`` (default 1e-10), the absolute error tolerance.
    dt : float, optional
        Overrides ``[simulation] dt``, the step of ``rk4`` (required with it).
    t_final : float, optional
        Overrides ``[simulation] t_final``, where the run ends.
    progress : bool or callable, default False
        ``True`` shows a progress bar over simulated time, on a terminal only; a callable is
        called as ``progress(t)`` with the simulated time reached so far, often (keep it cheap).
    max_wall_s : float, optional
        A wall-clock budget in seconds: a run still going after it ends as ``failed`` with a
        message saying so. It is checked between modes and, within a mode, at every step
        (scipy, rk4) or every ~50 ms (compiled), so a run that finishes before the first check
        keeps its outcome. No budget by default.
    terms : sequence of terms, optional
        Replaces the joint-space terms of L_p's bracket (default ``armnav.terms.TERMS``; see
        ``armnav.terms`` for how to write one): every integrator then uses them, the compiled
        one after compiling its kernel for them once.

    Returns
    -------
    Result
        The samples, the status and its message, the switch times and the proof checks.

    Raises
    ------
    ScenarioError
        An invalid option or ``t_eval``, or a scenario float64 cannot run (before any work).
    DomainError
        ``rk4`` would step out of the domain D (it never returns a trajectory that crossed a
        joint limit or a fixed obstacle); a smaller ``dt`` or an adaptive method avoids it. (A
        stage crossing a moving obstacle ends the run ``failed`` instead, MATH.md section 11.)
    TypeError
        ``scenario`` is not a Scenario.

    Examples
    --------
    >>> import armnav
    >>> res = armnav.simulate(armnav.paper_example(), t_final=100.0)
    >>> str(res.status), [round(t, 3) for t in res.switch_times]
    ('reached', [0.321, 0.513, 0.538, 1.215])
    >>> res.lyapunov_nonincreasing and res.domain_kept
    True
    >>> armnav.simulate(armnav.paper_example(), t_eval=[0.0, 0.5, 1.0]).t
    array([0. , 0.5, 1. ])
    """
    _require_scenario(scenario)
    if scenario.n_arms > 1:   # several arms (MATH.md section 11): the composite model
        from .arms_driver import simulate_arms
        return simulate_arms(scenario, t_eval=t_eval, method=method, rtol=rtol, atol=atol, dt=dt, t_final=t_final,
                             progress=progress, max_wall_s=max_wall_s, terms=terms)
    if scenario.in_arms_tables:   # K = 1 has no pair term: the one-chain model and kernel
        from .arms_result import one_arm_result
        return one_arm_result(scenario, simulate(scenario.arms[0], t_eval=t_eval, method=method, rtol=rtol,
                                                 atol=atol, dt=dt, t_final=t_final, progress=progress,
                                                 max_wall_s=max_wall_s, terms=terms))
    # the whole run holds signals: much of it is compiled code called from here (see signal_guard)
    with held_signals():
        return _simulate(scenario, t_eval, method, rtol, atol, dt, t_final, progress, max_wall_s, terms)


def _simulate(scenario, t_eval, method, rtol, atol, dt, t_final, progress, max_wall_s, terms):
    began = time.perf_counter()
    scenario, model, method, opts, t_eval = _prepare(scenario, t_eval, method, rtol, atol, dt, t_final, max_wall_s,
                                                     terms)
    t_final = scenario.simulation.t_final
    integrate = get_integrator(method)
    if "max_wall_s" in opts:
        opts["deadline"] = began + opts["max_wall_s"]
    if callable(progress):
        return _run(scenario, model, integrate, method, opts, t_eval, progress)
    if progress:
        from ..support.progress import time_progress
        with time_progress(t_final) as report:
            return _run(scenario, model, integrate, method, opts, t_eval, report)
    return _run(scenario, model, integrate, method, opts, t_eval)


def _require_scenario(scenario) -> None:
    if not isinstance(scenario, (Scenario, ArmsScenario)):
        raise TypeError(f"`scenario` must be an armnav.Scenario, got {type(scenario).__name__}")


def _prepare(scenario, t_eval=None, method=None, rtol=None, atol=None, dt=None, t_final=None, max_wall_s=None,
             terms=None):
    """Every check simulate() makes before any work; returns what the run needs."""
    _require_scenario(scenario)
    if t_final is not None:
        with warnings.catch_warnings():  # the scenario warned about its ordering when it was built
            warnings.simplefilter("ignore", OrderingWarning)
            scenario = scenario.replace(simulation=_replace(scenario.simulation, t_final=t_final))
    method, opts = _options(scenario, method, rtol, atol, dt, max_wall_s)
    t_eval = _check_t_eval(t_eval, scenario.simulation.t_final)
    method = resolve_method(scenario, method)
    model = Model.from_scenario(scenario, terms=terms)
    _check_scale(scenario, model, opts["rtol"])
    return scenario, model, method, opts, t_eval


def check(scenario, *, t_eval=None, method=None, rtol=None, atol=None, dt=None, t_final=None,
          progress=False, max_wall_s=None, terms=None) -> None:
    """Raise what :func:`simulate` with these arguments would raise before any work (else None)."""
    _require_scenario(scenario)
    if scenario.n_arms > 1:   # several arms: their driver's checks
        from .arms_driver import prepare
        prepare(scenario, t_eval, method, rtol, atol, dt, t_final, max_wall_s, terms)
        return
    _prepare(scenario.arms[0], t_eval, method, rtol, atol, dt, t_final, max_wall_s, terms)   # K = 1: the arm


def _stall_speed(scenario, model, timed: bool = True):
    return stall_speed(scenario, np.sum(model.lengths), timed)


def _reporting(dyn, report):
    """Let ``dyn.fun`` report the largest t it is called with (integrators expose no steps)."""
    fun = dyn.fun

    def fun_reporting(t, phi):
        report(t)
        return fun(t, phi)
    dyn.fun = fun_reporting
    return dyn


def _run(scenario, model, integrate, method, opts, t_eval, report=None):
    h = model.h
    t_final = scenario.simulation.t_final
    x0 = ModeDynamics(model, 1).end_effector(model.phi0)
    rule = RULES[scenario.control.switching](model, x0)
    v_stall = _stall_speed(scenario, model)
    stop_on_stall = scenario.simulation.stop_on_stall
    confirm = 0.01 * t_final  # with stop_on_stall, a stall must last this long to end the run
    log = _RunLog()

    def advance(p, t, x):
        """Switch while the end effector x is already past the next condition (forward only)."""
        while p <= h and rule.gap(p, x) <= 0:
            log.switch_times.append(t)
            p += 1
        if p == h + 1 and target_gap(model, x) <= 0 and not log.entries:
            log.entries.append(t)
        return p

    def gap_at(p, x):
        return rule.gap(p, x) if p <= h else target_gap(model, x)

    def run_mode(p, t, phi, t_end, watch_stall=True):
        dyn = ModeDynamics(model, p)
        if report is not None:
            _reporting(dyn, report)

        if p <= h:
            goal = DiskGap(*rule.disk(p))                     # the switch: terminal
        else:
            goal = DiskGap(*target_disk(model), terminal=False)   # entering the target
        kinds = {}
        if watch_stall:   # the end effector all but stopped, short of its goal
            kinds["stall"] = Stall(v_stall, goal, terminal=stop_on_stall)
        kinds["domain"] = Domain()                             # joint limits and obstacles
        kinds["switch" if p <= h else "target"] = goal
        names, events = list(kinds), list(kinds.values())
        seg = integrate(dyn, t, phi, t_end, events, opts)
        if report is not None:
            report(float(seg.t[-1]))
        log.add(p, seg, t)
        if watch_stall:
            log.stall_entries += seg.event_times[names.index("stall")]
        if "target" in names:
            log.entries += seg.event_times[names.index("target")]
        reason = None if seg.stopped_by is None else names[seg.stopped_by]
        if not seg.success:
            reason = "failed"
        return seg, reason, dyn

    def last(seg, dyn):
        """(t, phi, X, |dX/dt|) at the segment's end; X and the speed from the integrator's
        per-step facts when it has them (see Segment), else computed here."""
        phi = np.asarray(seg.y[-1], float)
        if seg.facts is not None:
            return float(seg.t[-1]), phi, seg.facts[-1, 0:2].copy(), float(seg.facts[-1, 3])
        return float(seg.t[-1]), phi, dyn.end_effector(phi), dyn.end_effector_speed(phi)

    def stalled(p, x, speed):
        return speed < v_stall and gap_at(p, x) > 0

    t, phi = 0.0, model.phi0.copy()
    x = x0
    p = advance(1, t, x)
    mode_start = t
    failure = None
    deadline = opts.get("deadline")
    while t < t_final:
        checkpoint()
        t_was = t
        seg, reason, dyn = run_mode(p, t, phi, t_final)
        p_run = p
        t, phi, x, speed = last(seg, dyn)
        if reason is None and not t > t_was:  # a guard: every pass of this loop must move on
            reason = "failed"
            seg.message = "no progress in time"
        if reason == "stall":
            # stop early only once the arm has stayed stopped, short of its goal, a while
            seg, reason, dyn = run_mode(p, t, phi, min(t_final, t + confirm), watch_stall=False)
            t, phi, x, speed = last(seg, dyn)
            if reason is None and stalled(p_run, x, speed):
                break
        if reason in ("failed", "domain"):
            # a moving obstacle that caught a link ends the run honestly, whichever way the
            # integrator saw it (steps vanishing in the squeeze, or the domain event)
            step = None if seg.contact is None else (*seg.contact[1:], opts.get("dt"))
            failure = obstacle_contact(scenario, model, t, phi, p, step)
        if reason == "failed":
            failure = failure or status_message("failed_integrator", t=t, p=p, why=seg.message)
            if deadline is not None and time.perf_counter() >= deadline:
                failure = _out_of_time(t, p, opts)
            break
        if reason == "domain":
            failure = failure or status_message("failed_domain", t=t, p=p)
            break
        if reason == "switch":
            log.switch_times.append(t)
            p = advance(p + 1, t, x)
            mode_start = t
        if deadline is not None and t < t_final and time.perf_counter() >= deadline:
            failure = _out_of_time(t, p, opts)
            break
    stall = None
    if failure is None and stalled(p_run, x, speed):
        # the first stop in the final mode: a brief stir afterwards (self-motion) does not undo it
        since = [s for s in log.stall_entries if s >= mode_start]
        stall = (since[0] if since else mode_start, p, gap_at(p_run, x))
    return assemble(scenario, model, rule, method, log.pieces, t_eval, log.switch_times, log.entries,
                    stall=stall, failure=failure, nfev=log.nfev, njev=log.njev, v_stall=v_stall,
                    lyapunov_rtol=LYAPUNOV_RTOL, tolerances=(opts["rtol"], opts["atol"]))


def _out_of_time(t, p, opts) -> str:
    return status_message("failed_out_of_time", t=t, p=p, budget=opts["max_wall_s"])


class _RunLog:
    def __init__(self):
        self.pieces = []          # (mode, segment, t_start)
        self.switch_times: list[float] = []
        self.entries: list[float] = []   # times X entered the target disk in mode h+1
        self.stall_entries: list[float] = []  # times the arm came to a stop short of its goal
        self.nfev = self.njev = 0

    def add(self, p, seg, t0):
        self.pieces.append((p, seg, t0))
        self.nfev += seg.nfev
        self.njev += seg.njev
