"""The driver of several arms (MATH.md section 11): one composite run, every arm switching alone.

Like :mod:`armnav.simulate` for one arm: the arms are integrated together in one combination
of modes until the first arm meets its rule's condition (located by root-finding on the
composite's switch event, the smallest gap of the arms that switch), that arm moves on, and
the run goes on to ``t_final``. A stall (every arm all but stopped while some arm is short of
its goal, for 1% of ``t_final``) with ``stop_on_stall`` ends it early; leaving the domain (a
joint limit, an obstacle, another arm) or the integrator failing ends it as ``failed``.
"""

from __future__ import annotations

import time

import numpy as np

from ..support.errors import ScenarioError
from ..support.text import short
from ..integrators import get_integrator
from ..support.signal_guard import checkpoint, held_signals
from .options import _check_t_eval, _options
from ..core.switching import RULES
from .arms_closed_loop import ArmsDynamics
from .arms_model import ArmsModel
from .arms_result import assemble_arms
from ..scenario.arms import ArmsScenario

def simulate_arms(scenario: ArmsScenario, *, t_eval=None, method=None, rtol=None, atol=None, dt=None,
                  t_final=None, progress=False, max_wall_s=None, terms=None):
    """Run several arms (``armnav.simulate`` hands an :class:`ArmsScenario` here): the
    same keywords, the result an :class:`~armnav.run.arms_result.ArmsResult`."""
    with held_signals():
        return _simulate(scenario, t_eval, method, rtol, atol, dt, t_final, progress, max_wall_s, terms)


def prepare(scenario, t_eval=None, method=None, rtol=None, atol=None, dt=None, t_final=None, max_wall_s=None,
            terms=None):
    """Every check before any work; returns (scenario, model, method, opts, t_eval)."""
    if terms is not None and "obstacles" not in [t.name for t in terms]:
        raise ScenarioError(f"`terms`: several arms need the term `obstacles` (each arm's slot of it holds the "
                            f"other arms' points), got {short([t.name for t in terms])}")
    if t_final is not None:
        from dataclasses import replace
        scenario = scenario.replace(simulation=replace(scenario.simulation, t_final=t_final))
    method, opts = _options(scenario.arms[0], method, rtol, atol, dt, max_wall_s)
    if method == "auto":
        method = "compiled"
    t_eval = _check_t_eval(t_eval, scenario.simulation.t_final)
    model = ArmsModel.from_scenario(scenario, terms=terms)
    from .scale import check_scale
    from ..scenario.arms import _renamed
    for a, (sc, m, bare) in enumerate(zip(scenario.arms, model.models, model.bare)):
        try:   # each arm's scale as one arm's, the other arms' points among its disks (weight arm_beta)
            check_scale(sc, m, opts["rtol"], arm_disks=m.m - bare.m, arm_beta=scenario.arm_beta)
        except ScenarioError as exc:
            raise ScenarioError(_renamed(str(exc), a)) from None
    return scenario, model, method, opts, t_eval


def _simulate(scenario, t_eval, method, rtol, atol, dt, t_final, progress, max_wall_s, terms):
    began = time.perf_counter()
    scenario, model, method, opts, t_eval = prepare(scenario, t_eval, method, rtol, atol, dt, t_final, max_wall_s,
                                                    terms)
    if "max_wall_s" in opts:
        opts["deadline"] = began + opts["max_wall_s"]
    report = progress if callable(progress) else None
    if progress is True:
        from ..support.progress import time_progress
        with time_progress(scenario.simulation.t_final) as bar:
            return _run(scenario, model, get_integrator(method), method, opts, t_eval, bar)
    return _run(scenario, model, get_integrator(method), method, opts, t_eval, report)


def stall_speed(scenario, model) -> float:
    """:func:`armnav.core.speed_limit.stall_speed` of the longest arm."""
    from ..core.speed_limit import stall_speed as timed
    return timed(scenario, max(float(np.sum(m.lengths)) for m in model.models))


def _run(scenario, model, integrate, method, opts, t_eval, report=None):
    t_final = scenario.simulation.t_final
    k = model.k
    starts = [p[-1] for p in model.positions(model.phi0)]
    rules = [RULES[sc.control.switching](m, x0) for sc, m, x0 in zip(scenario.arms, model.models, starts)]
    v_stall = stall_speed(scenario, model)
    stop_on_stall = scenario.simulation.stop_on_stall
    confirm = 0.01 * t_final
    pieces, combos = [], []         # (combination index, segment, t0); the combinations' modes
    switches = [[] for _ in range(k)]
    nfev = njev = 0

    def advance(modes, t, y):
        """Every arm already past its next condition switches (forward only)."""
        x = [p[-1] for p in model.positions(y)]
        modes = list(modes)
        for a in range(k):
            while modes[a] <= model.models[a].h and rules[a].gap(modes[a], x[a]) <= 0:
                switches[a].append(t)
                modes[a] += 1
        return tuple(modes)

    def run(modes, t, y, t_end, watch_stall=True):
        nonlocal nfev, njev
        dyn = ArmsDynamics(model, modes, rules, v_stall)
        names, events = dyn.events(watch_stall, stop_on_stall)
        seg = integrate(dyn, t, y, t_end, events, opts)
        if modes not in combos:
            combos.append(modes)
        pieces.append((combos.index(modes), seg, t))
        nfev += seg.nfev
        njev += seg.njev
        if report is not None:
            report(float(seg.t[-1]))
        reason = None if seg.stopped_by is None else names[seg.stopped_by]
        if not seg.success:
            reason = "failed"
        return seg, reason, dyn

    def stalled(dyn, y):
        return dyn.speed(y) < v_stall and dyn.gaps(y)[1] > 0

    t, y = 0.0, model.phi0.copy()
    modes = advance((1,) * k, t, y)
    failure = None
    stall = None
    deadline = opts.get("deadline")
    while t < t_final:
        checkpoint()
        t_was = t
        seg, reason, dyn = run(modes, t, y, t_final)
        t, y = float(seg.t[-1]), np.asarray(seg.y[-1], float)
        if reason is None and not t > t_was:
            reason, seg.message = "failed", "no progress in time"
        if reason == "stall":
            seg, reason, dyn = run(modes, t, y, min(t_final, t + confirm), watch_stall=False)
            t, y = float(seg.t[-1]), np.asarray(seg.y[-1], float)
            if reason is None and stalled(dyn, y):
                stall = t
                break
        if reason == "failed":
            failure = ("integrator", seg.message)
            if seg.contact is not None:   # rk4's next step would cross a moving obstacle
                failure = ("contact", (*seg.contact, opts["dt"]))
            if deadline is not None and time.perf_counter() >= deadline:
                failure = ("budget", opts["max_wall_s"])
            break
        if reason == "domain":
            failure = ("domain", None)
            break
        if reason == "switch":
            gaps = dyn.arm_gaps(y)
            gaps[dyn.goals[:, 4] == 0] = np.inf
            a = int(np.argmin(gaps))            # the arm whose condition was met here
            switches[a].append(t)
            modes = list(modes)
            modes[a] += 1
            modes = advance(tuple(modes), t, y)
        if deadline is not None and t < t_final and time.perf_counter() >= deadline:
            failure = ("budget", opts["max_wall_s"])
            break
    return assemble_arms(scenario, model, rules, method, pieces, combos, t_eval, switches, stall=stall,
                         failure=failure, nfev=nfev, njev=njev, v_stall=v_stall,
                         tolerances=(opts["rtol"], opts["atol"]))
