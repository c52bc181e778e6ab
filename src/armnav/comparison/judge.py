"""One success definition for every method, and the statistics of a method's rows.

A run is a sampled joint trajectory (t, phi) from t = 0 to where it ended (t_final, or earlier
when it came to rest). It **succeeds** when, replayed through the scenario's switching rule
(:mod:`armnav.core.switching`, forward only, as in :func:`armnav.simulate`), it has passed every
landmark in order and ends inside the target disk, with every joint margin S_k > 0 and every
link clear of every obstacle's safety disk at every sample, and the method itself reported no
failure. That is what ``status == "reached"`` with the proof checks kept means for an LbCS
run (:class:`armnav.Result`), whose rows are taken from the Result itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.lyapunov import margins_min_many
from ..core.switching import RULES, target_gap


@dataclass
class Row:
    """One method on one start pose: a line of ``compare.csv``."""

    method: str
    pose: int
    q: tuple
    reached: bool
    time_to_target: float | None
    path_length: float
    compute_s: float
    min_clearance: float | None
    min_margin: float
    landmarks_visited: int
    failure: str            # "" when reached, else why not (one sentence)


def path_length(points: np.ndarray) -> float:
    """Length of the end effector's polyline. (k, 2) -> float."""
    if len(points) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(points, axis=0).T)))


def _arm_facts(ac, switching, t, phi) -> dict:
    """One arm's part of a replay: its modes through its rule, its margins and obstacle clearances."""
    from ..integrators.kernels import clearances
    model, sc = ac.model, ac.scenario
    clearances_many = clearances(model.joint_set)
    phi = np.ascontiguousarray(phi, float)
    x = ac.arm.end_effector_many(phi)
    rule = RULES[switching](model, x[0])
    h = model.h
    p, entered, visited_at = 1, None, []
    for k in range(len(t)):
        while p <= h and rule.gap(p, x[k]) <= 0:
            visited_at.append(float(t[k]))
            p += 1
        if p == h + 1 and entered is None and target_gap(model, x[k]) <= 0:
            entered = float(t[k])
    margin = margins_min_many(model, phi)
    min_clearance, contact_at = None, None
    if model.m:
        radius = np.array([ob.radius for ob in sc.obstacles], float)
        from ..core.clearance import centers_at
        gap, safe = clearances_many(phi, model.base, model.fixed, model.jt, np.ascontiguousarray(centers_at(model, t)),
                                    radius, model.obstacle_radii - radius)[:2]
        min_clearance = float(np.min(gap))
        hit = np.flatnonzero(~(safe > 0))
        contact_at = float(t[hit[0]]) if hit.size else None
    if ac.arm.shapes is not None:   # issue 26's shapes, by the exact geometry at every sample
        pts = ac.arm.chain.positions(phi)
        shaped = np.array([ac.arm.shapes.clearance(row) for row in pts])
        min_clearance = float(np.min(shaped)) if min_clearance is None else min(min_clearance, float(np.min(shaped)))
        hit = np.flatnonzero(~(shaped > 0))
        shape_at = float(t[hit[0]]) if hit.size else None
    else:
        shape_at = None
    bad = np.flatnonzero(~(margin > 0))
    return {"p": p, "h": h, "entered": entered, "visited": min(len(visited_at), h), "path_length": path_length(x),
            "min_margin": float(np.min(margin)), "min_clearance": min_clearance, "contact_at": contact_at,
            "shape_at": shape_at,
            "limit_at": float(t[bad[0]]) if bad.size else None,
            "inside": p == h + 1 and target_gap(model, x[-1]) <= 0, "t_end": float(t[-1])}


def arm_gaps_many(geo, q) -> np.ndarray:
    """At every sample, the smallest d - (r_a + r_b) over every link of one arm and every point of
    another (MATH.md section 11). (k, n) -> (k,); inf for one arm."""
    return np.array([geo.arm_clearance_of(geo.points(row)) for row in np.asarray(q, float)])


def replay(ctx, run) -> dict:
    """The facts of a sampled run (a :class:`armnav.comparison.method.Run`) under the common
    success definition (see the module): of several arms, every arm's, and the arms apart."""
    geo, t = ctx.geometry, run.t
    per = [_arm_facts(ac, ctx.scenario.control.switching, t, run.q[:, s]) for ac, s in zip(ctx.arms, geo.slices)]
    several = len(per) > 1
    of = [f" of arm {a + 1}" if several else "" for a in range(len(per))]
    why = run.failure
    for f, w in zip(per, of):
        if why is None and f["contact_at"] is not None:
            why = f"contact: a link{w} entered an obstacle's safety disk at t = {f['contact_at']:.4g}"
        if why is None and f["shape_at"] is not None:
            why = (f"contact: a link{w} touched a polygon, a wall, the box's side or another of its links at "
                   f"t = {f['shape_at']:.4g}")
    gaps = arm_gaps_many(geo, run.q) if several else np.full(len(t), np.inf)
    if why is None and several:
        hit = np.flatnonzero(~(gaps > 0))
        if hit.size:
            why = f"contact: two arms came within r_a + r_b at t = {float(t[hit[0]]):.4g}"
    for f, w in zip(per, of):
        if why is None and f["limit_at"] is not None:
            why = f"joint limit crossed at t = {f['limit_at']:.4g}" + (f" ({w[4:]})" if w else "")
    for f, w in zip(per, of):
        if why is None and not f["inside"]:
            why = (f"did not reach landmark {f['p']}{w} by t = {f['t_end']:.4g}" if f["p"] <= f["h"] else
                   f"not inside the target disk{w} at t = {f['t_end']:.4g}")
    clear = [f["min_clearance"] for f in per if f["min_clearance"] is not None]
    if several:
        clear.append(float(np.min(gaps)))
    entered = [f["entered"] for f in per]
    return {"reached": why is None, "time_to_target": max(entered) if why is None else None,
            "path_length": float(sum(f["path_length"] for f in per)), "min_clearance": min(clear) if clear else None,
            "min_margin": min(f["min_margin"] for f in per), "landmarks_visited": sum(f["visited"] for f in per),
            "failure": why or ""}


def from_result(result) -> dict:
    """The same facts of an LbCS run, from its :class:`armnav.Result` (what ``armnav run``
    reports); of several arms (the composite's result), the path length summed over the arms and
    the clearance the smaller of the obstacles' and the arms' (d - r_a - r_b)."""
    reached = result.status == "reached" and result.proof_ok
    t_end = float(result.t[-1])
    times = np.union1d(result.t, np.linspace(0.0, t_end, 4001))
    length, clear, visited = 0.0, [], 0
    for r in result.arms:            # one record per arm (a one-arm Result is its own)
        x = r.scenario.arm.chain.positions(r.at(times))[:, -1]   # any joint types (MATH.md section 10)
        length += path_length(x)
        if r.min_clearance is not None:
            clear.append(r.min_clearance)
        visited += min(len(r.switch_times), len(r.scenario.landmarks))
    if result.n_arms > 1:
        clear.append(float(result.min_arm_clearance))
    why = ""
    if not reached:
        why = f"{result.status}: {result.message}"
    return {"reached": reached, "time_to_target": result.time_to_target if reached else None,
            "path_length": length, "min_clearance": min(clear) if clear else None,
            "min_margin": float(result.min_margin), "landmarks_visited": visited, "failure": why}


def _median(values):
    v = [x for x in values if x is not None and math.isfinite(x)]
    return float(np.median(v)) if v else None


def summarize(rows: list[Row], setup_s: float) -> dict:
    """A method's line of ``compare.json``: counts, success rate and its 95% Wilson interval, the
    medians over the runs that reached (time to target, path length) and over all runs (compute
    time), the smallest clearance and margin over all runs, and the failures by kind."""
    from ..support.stats import wilson_interval
    n = len(rows)
    ok = [r for r in rows if r.reached]
    lo, hi = wilson_interval(len(ok), n)
    clear = [r.min_clearance for r in rows if r.min_clearance is not None]
    kinds: dict[str, int] = {}
    for r in rows:
        if not r.reached:
            kind = r.failure.split(":")[0].split(" at t")[0].strip()
            kinds[kind] = kinds.get(kind, 0) + 1
    return {
        "runs": n,
        "reached": len(ok),
        "success_rate": len(ok) / n if n else None,
        "wilson": [lo, hi],
        "median_time_to_target": _median(r.time_to_target for r in ok),
        "median_path_length": _median(r.path_length for r in ok),
        "median_compute_s": _median(r.compute_s for r in rows),
        "setup_s": setup_s,
        "min_clearance": min(clear) if clear else None,
        "min_margin": min((r.min_margin for r in rows), default=None),
        "failures": dict(sorted(kinds.items())),
    }
