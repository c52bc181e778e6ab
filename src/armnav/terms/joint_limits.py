"""The joint-limit barrier term T = sum_k tau_k / S_k of eq. (8) (MATH.md section 3).

The n+1 margins: S_1 = phi_1 - theta (the paper prints theta - phi_1, negative on its own
example), S_2 = pi - theta - |phi_1|, S_{i+1} = phimax_i - |phi_i| for i = 2..n, with |.|
smoothed within SOFT_ABS of 0 (:func:`soft_abs`, MATH.md section 9). The domain D is where
all S_k > 0. T is separable (each S_k depends on one joint), so its Hessian is diagonal and
the structured O(n) solve of the compiled path keeps working with it.

Parameters (``pack``): ``[theta, tau_1..tau_{n+1}, phimax_2..phimax_n]``. Cost O(n).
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


@njit(**_JIT)
def margins(phi, tp, o, out):
    """out (n+1,) = S_1..S_{n+1} at phi (n,); returns min_k S_k."""
    n = phi.shape[0]
    theta = tp[o]
    jm = o + n + 2
    ab = soft_abs(phi[0])[0]
    out[0] = phi[0] - theta
    out[1] = math.pi - theta - ab
    smin = min(out[0], out[1])
    for i in range(1, n):
        out[i + 1] = tp[jm + i - 1] - soft_abs(phi[i])[0]
        smin = min(smin, out[i + 1])
    return smin


@njit(inline="always", **_JIT)
def value_grad(phi, px, py, tp, o, grad, diag):
    """T (returned with min_k S_k); grad += dT/dphi and, unless diag is empty, diag +=
    d^2T/dphi_i^2 (T is separable: that is its whole Hessian). Where min S_k <= 0 the rest is
    meaningless."""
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


@njit(**_JIT)
def hess_dense(phi, px, py, tp, o, scale, hess):
    """Nothing: T's Hessian is diagonal (value_grad gives it)."""
    return


def pack(model) -> np.ndarray:
    return np.concatenate([[model.theta], model.tau, model.joint_max]).astype(float)


def margin_name(k: int) -> tuple[int, str]:
    """The joint that margin S_{k+1} (0-based k, as :func:`margins` orders them) belongs to,
    and its formula: the one table of the margins' names (messages, reports, errors)."""
    if k == 0:
        return 1, "S_1 = phi_1 - theta"
    if k == 1:
        return 1, "S_2 = pi - theta - |phi_1|"
    return k, f"S_{k + 1} = phimax_{k} - |phi_{k}|"


def margin_names(model) -> list[str]:
    return [margin_name(k)[1] for k in range(model.n + 1)]


@njit(cache=True, error_model="numpy")
def margins_min_many(phis, tp):
    """min_k S_k at every row of phis (k, n) -> (k,)."""
    out = np.empty(phis.shape[0])
    s = np.empty(phis.shape[1] + 1)
    for j in range(phis.shape[0]):
        out[j] = margins(phis[j], tp, 0, s)
    return out
