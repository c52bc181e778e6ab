"""The joint-limit barrier term T = sum_k tau_k / S_k of eq. (8) (MATH.md sections 3, 10).

The margins, in chain order. A revolute joint 1: S = phi_1 - theta (the paper prints
theta - phi_1, negative on its own example) and S = pi - theta - |phi_1|; a revolute joint
i >= 2: S = phimax_i - |phi_i|, with |.| smoothed within SOFT_ABS of 0 (:func:`soft_abs`,
MATH.md section 9). A prismatic joint (any i): S = l_i - l_min_i and S = l_max_i - l_i. An
all-revolute arm has the paper's n+1 margins S_1..S_{n+1}. The domain D is where all S_k > 0.
T is separable (each S_k depends on one joint), so its Hessian is diagonal and the
structured O(n) solve of the compiled path keeps working with it.

Each joint's margins come from its type's module (``limits``, :mod:`armnav.joints`) as one
row (form, a, b) of three forms: LOW_ABS (S = q - a and S = b - |q|: revolute joint 1), ABS
(S = b - |q|: one margin) and BOX (S = q - a and S = b - q: prismatic).
Parameters (``pack``): an all-revolute arm ``[0, theta, tau_1..tau_{n+1}, phimax_2..phimax_n]``
(the paper's arm: its own loop, no form tests); any other chain ``[1, then per joint:
form, a, b, tau_a, tau_b]`` (tau_b unused by ABS). Cost O(n).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# |phi| in the margins is smoothed within ~SOFT_ABS of 0: sqrt(phi^2 + e^2) - e. With the
# exact kink, the barrier force on a joint flips sign at phi_i = 0, and where it outweighs
# the task force the joint slides along phi_i = 0: every adaptive integrator then chatters
# across the kink and crawls. Smoothed, the slide is a thin stiff layer that an implicit
# method crosses in a few steps. Elsewhere the values differ from |phi| by < 1e-9 rad, and
# sign(0) = 0 still holds.
SOFT_ABS = 1e-9

_JIT = dict(cache=True, error_model="numpy", _nrt=False)


@njit(**_JIT)
def soft_abs(a):
    """sqrt(a^2 + e^2) - e, e = SOFT_ABS; its slope and its curvature (scalars)."""
    r = math.sqrt(a * a + SOFT_ABS * SOFT_ABS)
    return r - SOFT_ABS, a / r, SOFT_ABS * SOFT_ABS / (r * r * r)


# the forms of a joint's margins (pack()): q - a and b - |q| (revolute joint 1), b - |q|
# (revolute joint i >= 2), q - a and b - q (prismatic)
LOW_ABS, ABS, BOX = 0, 1, 2
FORMS = {"low_abs": LOW_ABS, "abs": ABS, "box": BOX}
STRIDE = 5


@njit(**_JIT)
def margins(q, tp, o, out):
    """out = the margins S_k at q (n,), in chain order (as :func:`margin_names`); returns
    their minimum and how many there are."""
    n = q.shape[0]
    k = 0
    smin = np.inf
    if tp[o] == 0.0:   # all revolute: [0, theta, tau.., phimax..]
        theta = tp[o + 1]
        jm = o + n + 3
        out[0] = q[0] - theta
        out[1] = math.pi - theta - soft_abs(q[0])[0]
        for i in range(1, n):
            out[i + 1] = tp[jm + i - 1] - soft_abs(q[i])[0]
        k = n + 1
    for i in range(n if tp[o] != 0.0 else 0):
        b = o + 1 + STRIDE * i
        kind = tp[b]
        if kind == BOX:
            out[k] = q[i] - tp[b + 1]
            out[k + 1] = tp[b + 2] - q[i]
            k += 2
        elif kind == LOW_ABS:
            out[k] = q[i] - tp[b + 1]
            out[k + 1] = tp[b + 2] - soft_abs(q[i])[0]
            k += 2
        else:
            out[k] = tp[b + 2] - soft_abs(q[i])[0]
            k += 1
    for j in range(k):
        smin = min(smin, out[j])
    return smin, k


@njit(inline="always", **_JIT)
def _value_grad_revolute(phi, tp, o, grad, diag):
    """value_grad of an all-revolute arm, tp[o:] = [theta, tau_1..tau_{n+1}, phimax_2..phimax_n]."""
    n = phi.shape[0]
    want = diag.shape[0] > 0
    theta = tp[o]
    tau = o + 1
    jm = o + n + 2
    a = phi[0]
    ab, sg, cv = soft_abs(a)
    s1 = a - theta
    s2 = math.pi - theta - ab
    smin = min(s1, s2)
    big_t = 0.0
    if s1 > 0.0 and s2 > 0.0:
        q1 = tp[tau] / s1
        q2 = tp[tau + 1] / s2
        big_t = q1 + q2
        grad[0] += -q1 / s1 + q2 / s2 * sg
        if want:
            diag[0] += 2.0 * q1 / (s1 * s1) + 2.0 * q2 / (s2 * s2) * sg * sg + q2 / s2 * cv
    for i in range(1, n):
        ab, sg, cv = soft_abs(phi[i])
        s = tp[jm + i - 1] - ab
        if s < smin:
            smin = s
        if s > 0.0:
            q = tp[tau + i + 1] / s
            big_t += q
            grad[i] += q / s * sg
            if want:
                diag[i] += 2.0 * q / (s * s) * sg * sg + q / s * cv
    return big_t, smin


@njit(inline="always", **_JIT)
def value_grad(t, q, px, py, tp, o, grad, diag, gp):
    """T (returned with min_k S_k); grad += dT/dq and, unless diag is empty, diag +=
    d^2T/dq_i^2 (T is separable: that is its whole Hessian). Where min S_k <= 0 the rest is
    meaningless."""
    if tp[o] == 0.0:
        return _value_grad_revolute(q, tp, o + 1, grad, diag)
    n = q.shape[0]
    want = diag.shape[0] > 0
    smin = np.inf
    big_t = 0.0
    for i in range(n):
        b = o + 1 + STRIDE * i
        kind = tp[b]
        if kind == ABS:
            ab, sg, cv = soft_abs(q[i])
            s = tp[b + 2] - ab
            if s < smin:
                smin = s
            if s > 0.0:
                qq = tp[b + 3] / s
                big_t += qq
                grad[i] += qq / s * sg
                if want:
                    diag[i] += 2.0 * qq / (s * s) * sg * sg + qq / s * cv
            continue
        if kind == LOW_ABS:
            a = q[i]
            ab, sg, cv = soft_abs(a)
            s1 = a - tp[b + 1]
            s2 = tp[b + 2] - ab
        else:   # prismatic: l - l_min, l_max - l (the second's slope -1: as soft_abs's +1)
            sg = 1.0
            cv = 0.0
            s1 = q[i] - tp[b + 1]
            s2 = tp[b + 2] - q[i]
        smin = min(smin, s1, s2)
        if s1 > 0.0 and s2 > 0.0:
            q1 = tp[b + 3] / s1
            q2 = tp[b + 4] / s2
            big_t += q1 + q2
            grad[i] += -q1 / s1 + q2 / s2 * sg
            if want:
                diag[i] += 2.0 * q1 / (s1 * s1) + 2.0 * q2 / (s2 * s2) * sg * sg + q2 / s2 * cv
    return big_t, smin


@njit(**_JIT)
def hess_dense(t, q, px, py, tp, o, scale, hess, hb):
    """Nothing: T's Hessian is diagonal (value_grad gives it)."""
    return


def _rows(arm):
    """Each joint's margin row (form code, a, b) and formulas, from its type (:mod:`armnav.joints`);
    ``arm`` a scenario's Arm or a Model (which keeps them: ``Model.margin_rows``)."""
    kept = getattr(arm, "margin_rows", None)
    if kept is not None:
        return kept
    return rows_of(arm)


def rows_of(arm):
    from ..joints import all_limits, of_arm
    out = []
    for t, lim in zip(of_arm(arm), all_limits(arm)):
        ((form, a, b),), names = t.limits(lim)
        if form not in FORMS:
            raise ValueError(f"joint type {t.name!r}: a margin's form must be one of {', '.join(FORMS)}, got {form!r}")
        out.append((FORMS[form], float(a), float(b), names))
    return out


def count(model) -> int:
    """How many margins the model's (or a scenario Arm's) joints have: 2 for a LOW_ABS or BOX
    row (joint 1, each prismatic joint), else 1."""
    if not _mixed(model):
        return model.n + 1
    return sum(1 if form == ABS else 2 for form, *_ in _rows(model))


def _mixed(model) -> bool:
    """Whether the margins take the per-joint row form: any joint not revolute (a Model's
    all_revolute, or a scenario Arm's names), or ``angle_limits`` given (MATH.md section 12;
    the paper's own loop only for the paper's limits)."""
    if getattr(model, "angle_limits", None) is not None:
        return True
    revolute = getattr(model, "all_revolute", None)
    if isinstance(revolute, bool):
        return not revolute
    return any(t != "revolute" for t in model.types)


def pack(model) -> np.ndarray:
    """The term's parameters (:func:`pack_of`); a Model keeps its own (``Model.limit_params``:
    a run's scale check, kernel and result each take them)."""
    kept = getattr(model, "limit_params", None)
    return kept if kept is not None else pack_of(model)


def pack_of(model) -> np.ndarray:
    """The term's parameters of a Model or a scenario Arm, computed."""
    n = model.n
    tau = np.broadcast_to(np.asarray(model.tau, float), (count(model),))
    if not _mixed(model):
        return np.concatenate([[0.0, model.theta], tau, model.joint_max]).astype(float)
    out = np.zeros(1 + STRIDE * n)
    out[0] = 1.0
    k = 0
    for i, (form, a, b, _) in enumerate(_rows(model)):
        row = out[1 + STRIDE * i: 1 + STRIDE * (i + 1)]
        if form == ABS:
            row[:] = form, a, b, tau[k], 0.0
            k += 1
        else:
            row[:] = form, a, b, tau[k], tau[k + 1]
            k += 2
    return out


def pack_ranges(ranges, tau) -> np.ndarray:
    """The term's parameters for general joint ranges (``angle_limits``, MATH.md section 12):
    one [min, max] per joint, the box form S = q - min, S = max - q with tau_k / S each (tau one
    number or one per margin, 2 per joint). The paper's joint 1 is the range [theta, pi - theta]."""
    r = np.asarray(ranges, float).reshape(-1, 2)
    bad = ~(np.isfinite(r).all(axis=1) & (r[:, 0] < r[:, 1]))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"`angle_limits` must be [min, max] with min < max per joint, got {r[i].tolist()!r} "
                         f"for joint {i + 1}")
    tau = np.broadcast_to(np.asarray(tau, float), (2 * r.shape[0],))
    out = np.zeros(1 + STRIDE * r.shape[0])
    out[0] = 1.0
    for i, (a, b) in enumerate(r):
        out[1 + STRIDE * i: 1 + STRIDE * (i + 1)] = BOX, a, b, tau[2 * i], tau[2 * i + 1]
    return out


def margin_owners(model) -> list[tuple[int, str]]:
    """For each margin, in the order of :func:`margins`: its joint (1-based) and its formula."""
    if not _mixed(model):
        return [margin_name(k) for k in range(model.n + 1)]
    out = []
    k = 1
    for i, (*_, names) in enumerate(_rows(model)):
        for name in names:
            out.append((i + 1, f"S_{k} = {name}"))
            k += 1
    return out


def margin_name(k: int, model=None) -> tuple[int, str]:
    """The joint that margin S_{k+1} (0-based k, as :func:`margins` orders them) belongs to,
    and its formula: the one table of the margins' names (messages, reports, errors). Without
    a model, of an all-revolute arm."""
    if model is not None:
        return margin_owners(model)[k]
    if k == 0:
        return 1, "S_1 = phi_1 - theta"
    if k == 1:
        return 1, "S_2 = pi - theta - |phi_1|"
    return k, f"S_{k + 1} = phimax_{k} - |phi_{k}|"


def margin_names(model) -> list[str]:
    return [name for _, name in margin_owners(model)]


@njit(cache=True, error_model="numpy")
def margins_min_many(qs, tp):
    """min_k S_k at every row of qs (k, n) -> (k,)."""
    out = np.empty(qs.shape[0])
    s = np.empty(2 * qs.shape[1] + 1)
    for j in range(qs.shape[0]):
        out[j] = margins(qs[j], tp, 0, s)[0]
    return out


@njit(cache=True, error_model="numpy")
def margins_many(qs, tp, count):
    """Every margin at every row of qs (k, n) -> (k, count)."""
    out = np.empty((qs.shape[0], count))
    s = np.empty(2 * qs.shape[1] + 1)
    for j in range(qs.shape[0]):
        margins(qs[j], tp, 0, s)
        out[j] = s[:count]
    return out
