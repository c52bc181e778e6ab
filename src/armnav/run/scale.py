"""What float64 must hold for a run, checked before any work (one arm, or each arm of several).

:func:`check_scale`: the coordinates must resolve the shortest link and every disk's radius
(positions are computed absolutely), and at the start L_p and the joint speeds must be finite:
an upper bound on their size (:func:`_magnitude`, with the barriers beta / W of section 8) says
when to evaluate them. An error names what is too large: the coordinates, a moving obstacle's
far places, an obstacle's ``beta`` (a disk, a polygon, a wall), ``workspace.beta``,
``control.arm_beta``, or the lengths and gains.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.closed_loop import ModeDynamics
from ..core.lyapunov import joint_margins
from ..support.errors import ScenarioError
from .model import Model


def _magnitude(model: Model, big: float, barrier: float = 0.0) -> float:
    """An upper bound, up to constant factors (far below the 1e14 between the 1e140 it is
    compared with and 1.3e154, where |dX/dt|^2 overflows), of the end-effector speed at the
    start: n g R (R^3 (xi + eta R^2 + T + B) + R^2 T / S_min), with R the coordinate scale,
    T = sum tau_k / S_k, S_min the smallest margin (eqs. 7-12) and B = sum beta_k / W_ik the
    obstacle barriers at the start (section 8; several arms: the other arms' points too; with
    section 12's polygons, walls and box a bound of theirs, :func:`_geometry_barriers`)."""
    s = joint_margins(model, model.phi0)
    s_min = float(s.min())   # the arrays' own reductions: np.min's, without its dispatch
    if not s_min > 0:
        return np.inf
    big_t = float((model.tau / s).sum())
    r = big + 1.0
    bracket = model.xi + float(model.eta.max()) * r * r + big_t + barrier
    return model.n * float(model.gain.max()) * r * (r * r * r * bracket + r * r * big_t / s_min)


def _barriers(arm, model: Model) -> np.ndarray:
    """sum over links of beta_k / W_ik at the start, per obstacle disk k of ``model`` (section 8);
    inf for a disk the arm touches."""
    if model.m == 0:
        return np.zeros(0)
    from ..core.clearance import clearance_functions
    pts = np.asarray(arm.chain.positions(arm.initial_state), float)
    with np.errstate(all="ignore"):
        w = clearance_functions(pts, model.obstacle_centers, model.obstacle_radii)   # (n, m)
        per = np.where(w > 0, model.obstacle_beta / np.where(w > 0, w, 1.0), np.inf)
        return np.sum(per, axis=0)


def _geometry_barriers(arm, model: Model) -> list:
    """(bound, field, beta) per polygon, wall and the workspace box of ``model.geometry`` (MATH.md
    section 12): an upper bound of its barriers at the start, beta times the number of its
    pairs over the smallest W (psi(W) <= 1/W); the self pairs have no weight of the file's."""
    g = model.geometry
    if g is None:
        return []
    from ..core.clearance import box_clearances, shape_clearances
    pts = np.asarray(arm.chain.positions(arm.initial_state), float)
    n = pts.shape[0] - 1
    out = []
    with np.errstate(all="ignore"):
        shapes = [(v, r, b, name) for v, r, b, name in zip(g.polygons, g.polygon_safety, g.polygon_beta, g.polygon_names)]
        shapes += [(w, r, b, name) for w, r, b, name in zip(g.walls, g.wall_safety, g.wall_beta, g.wall_names)]
        clearances = _start_clearances(pts, [v for v, _, _, _ in shapes], shape_clearances)
        for (v, r, b, name), d in zip(shapes, clearances):
            w = (float(np.min(d)) ** 2 - r * r) / 2
            out.append((b * n * (1 + len(v)) / w if w > 0 else np.inf, f"{name}.beta", float(b)))
        if g.bounds is not None:
            w = float(np.min(box_clearances(pts, g.bounds)))
            out.append((g.bounds_beta * 4 * n / w if w > 0 else np.inf, "workspace.beta", float(g.bounds_beta)))
    return out


SQUARES_FIT = 1e100   # coordinates up to this: no square or product of two differences overflows


def _start_clearances(pts, shapes, numpy_clearances) -> list:
    """Each shape's (n,) clearances of the start pose pts (n+1, 2): compiled
    (``terms.polygons.shape_clearances_many``, NumPy's arithmetic step for step: the same bits)
    where every coordinate is finite and within SQUARES_FIT, so that no inf or NaN can arise
    (NumPy's and the compiled min differ only there); else NumPy's own, whose inf and NaN the
    refusals go by. The compiled twin costs a hundredth of NumPy's per shape."""
    def fits(a):
        return a.size == 0 or bool(np.all(np.abs(a) <= SQUARES_FIT))   # False for inf and NaN
    if not (fits(pts) and all(fits(np.asarray(v, float)) for v in shapes)):
        return [numpy_clearances(pts, v) for v in shapes]
    from ..terms.polygons import shape_clearances_many
    flat = np.ascontiguousarray(pts[None], dtype=float)
    return [shape_clearances_many(flat, np.ascontiguousarray(v, dtype=float))[0] for v in shapes]


def check_scale(scenario, model: Model, rtol: float, arm_disks: int = 0, arm_beta=None) -> None:
    """Reject, before any work, a scenario that float64 cannot represent well enough to run.

    Positions are computed absolutely (base + sum of links), so their rounding is eps times
    the largest coordinate M; over the shortest link L_min that is an angle error eps M / L_min,
    which must stay below the tolerance asked of the angles, rtol (else the links vanish into
    rounding and a run "reaches" a target it cannot resolve); a disk's radius must be resolved
    to 0.1%. A moving obstacle's far places count too, as do the corners of polygons and walls and
    the box's sides (the same rule for every kind), and are named when they alone are too far.
    And L_p grows like (lengths)^4 and like the barrier weights: at the start it and the joint
    speeds must be finite. ``arm_disks``: the last disks of ``model`` are other arms' points
    (weight ``arm_beta``, several arms: MATH.md section 11).
    """
    eps = np.finfo(float).eps
    arm = scenario.arm
    points = [arm.base] + [d.center for d in (*scenario.landmarks, scenario.target)]
    # (coordinate, field, what) of the places only an obstacle goes to: named when they alone are too far
    far = [(max(abs(c) for v in shape.vertices for c in v), f"{shape.name}.{key}", f"has {part} at a coordinate of")
           for key, part, shapes in (("polygon", "a corner", scenario.polygons), ("segment", "an end", scenario.walls))
           for shape in shapes]
    if scenario.workspace is not None:
        far.append((max(abs(c) for r in scenario.workspace.bounds for c in r), "workspace.bounds",
                    "has a side at a coordinate of"))
    for k, ob in enumerate(getattr(scenario, "obstacles", ())):
        label = f"obstacles[{k}]"   # as the scenario's own checks name it
        points.append(ob.center)
        if getattr(ob, "path", None):
            far += [(max(abs(v) for v in p[1:]), f"{label}.path", "goes to a coordinate of") for p in ob.path]
        if getattr(ob, "velocity", None):
            end = tuple(c + v * scenario.simulation.t_final for c, v in zip(ob.center, ob.velocity))
            far.append((max(abs(v) for v in end), f"{label}.velocity", "goes to a coordinate of"))
    longest = arm.max_lengths()
    shortest = min(arm.lengths)
    for i, (lo, _) in zip(arm.prismatic, arm.length_limits or ()):
        shortest = min(shortest, lo)   # a prismatic link may shrink to its l_min
    reach = float(np.sum(longest))
    fixed = max(max(abs(v) for v in pt) for pt in points) + reach
    if math.isfinite(fixed) and eps * fixed <= rtol * shortest:
        for coord, where, what in far:   # the arm and the disks are resolved: a far place is the obstacle's fault
            if not (math.isfinite(coord) and eps * (coord + reach) <= rtol * shortest):
                when = " by t_final" if what.startswith("goes") else ""
                raise ScenarioError(f"`{where}` {what} {coord:.3g}{when}: float64 cannot "
                                    f"resolve the arm's shortest link ({shortest:.3g}) there (rounding "
                                    f"{eps * (coord + reach):.2g}, more than rtol = {rtol:g} of the link); keep "
                                    f"it within {rtol * shortest / eps - reach:.3g} of the origin")
    big = max([fixed] + [coord + reach for coord, _, _ in far])
    if not math.isfinite(big):
        raise ScenarioError(f"`arm.lengths` and the coordinates overflow float64: the arm reaches "
                            f"{reach:.3g} (lengths up to {max(longest):.3g})")
    if not eps * big <= rtol * shortest:
        raise ScenarioError(f"`arm.lengths`: the shortest link ({shortest:.3g}) is below what float64 resolves "
                            f"at coordinates up to {big:.3g} (rounding {eps * big:.2g}, more than rtol = {rtol:g} "
                            f"of the link); move the origin near the arm or use larger units")
    for label, d in scenario._disks():
        if not eps * big <= 1e-3 * d.radius:
            raise ScenarioError(f"`{label}.radius` = {d.radius!r} is below what float64 resolves at coordinates "
                                f"up to {big:.3g}: a radius must be at least {eps * big / 1e-3:.2g}, 1000 times "
                                f"the rounding {eps * big:.2g} there, to be resolved to 0.1%")
    per = _barriers(arm, model)
    shapes = _geometry_barriers(arm, model)
    barrier = (float(per.sum()) if per.size else 0.0) + sum(bound for bound, _, _ in shapes)
    if _magnitude(model, big, barrier) < 1e140:  # far from overflow (of |dX/dt|^2, the first): skip the rest
        return
    from ..core.lyapunov import joint_velocity_many, lyapunov_many
    one = np.ones(1, int)
    with np.errstate(all="ignore"):
        lp = lyapunov_many(model, one, model.phi0[None, :])[0]
        v = joint_velocity_many(model, one, model.phi0[None, :])[0]
        speed = ModeDynamics(model, 1).end_effector_speed(model.phi0)
    # the compiled kernel squares |dX/dt| (and the Hessian is of the same size): that must be finite too
    if np.isfinite(lp) and np.all(np.isfinite(v)) and np.isfinite(speed * speed):
        return
    at = (f"L_1 = {lp:.3g}, largest joint speed {np.max(np.abs(v)):.3g}, end-effector speed {speed:.3g}")
    if (per.size or shapes) and _magnitude(model, big) < 1e140:   # the barriers alone make it overflow: name the weight
        top = max(shapes, key=lambda s: s[0], default=None)
        if top is not None and not (per.size and float(np.max(per)) >= top[0]):
            bound, field, beta = top
            raise ScenarioError(f"`{field}` = {beta!r} overflows float64 at the start: its barriers (MATH.md "
                                f"section 12) sum to up to {bound:.3g} ({at}); use a smaller beta")
        k = int(np.argmax(per))
        if k >= model.m - arm_disks:
            from ..scenario.arms import DEFAULT_ARM_BETA
            raise ScenarioError(f"`control.arm_beta` = {arm_beta!r} overflows float64 at the start: the arm-to-arm "
                                f"barrier arm_beta / W sums to {float(np.sum(per[model.m - arm_disks:])):.3g} ({at}); "
                                f"use a smaller arm_beta (the default is {DEFAULT_ARM_BETA:g})")
        raise ScenarioError(f"`obstacles[{k}].beta` = {float(model.obstacle_beta[k])!r} overflows float64 at the start: its "
                            f"barrier beta / W sums to {float(per[k]):.3g} ({at}); use a smaller beta")
    raise ScenarioError(f"the scenario overflows float64 at the start: {at} (L_p grows like the 4th "
                        f"power of `arm.lengths`, up to {max(arm.lengths):.3g} here, and linearly in "
                        f"`control.gain`, `control.xi`, `control.tau` and `eta`)")
