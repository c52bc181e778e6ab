"""Lyapunov functions of the LbCS (paper Sec. IV, eqs. 6-12) and their exact derivatives.

``L_p = C (xi + eta_p A_p + sum_k tau_k / S_k)`` (8) with ``A_p = |X - c_p|^2 / 2`` (6),
``C = |X - c_rho|^2 / 2`` (7) and the n+1 joint-limit margins S_k (MATH.md section 3).
A scenario with obstacles adds ``B = sum_ik beta_k / W_ik`` inside the bracket (MATH.md
section 8, :mod:`armnav.obstacles`).
Everything here is a pure function of a :class:`~armnav.model.Model`, the mode p (1..h+1)
and the joint angles phi (n,). Costs are O(n), except the Hessian, which is O(n^2).
"""

from __future__ import annotations

import numpy as np

from .kinematics import end_effector, joint_positions, levers
from .obstacles import barrier, barrier_and_gradient, barrier_hessian_fd


# |phi| in the margins is smoothed within ~SOFT_ABS of 0: sqrt(phi^2 + e^2) - e. With the
# exact kink, the barrier force on a joint flips sign at phi_i = 0, and where it outweighs
# the task force the joint slides along phi_i = 0: every adaptive integrator then chatters
# across the kink and crawls. Smoothed, the slide is a thin stiff layer that an implicit
# method crosses in a few steps. Elsewhere the values differ from |phi| by < 1e-9 rad, and
# sign(0) = 0 still holds.
SOFT_ABS = 1e-9


def soft_abs(phi):
    """sqrt(phi^2 + e^2) - e, e = SOFT_ABS; its derivative and second derivative."""
    r = np.sqrt(phi * phi + SOFT_ABS * SOFT_ABS)
    return r - SOFT_ABS, phi / r, SOFT_ABS * SOFT_ABS / (r * r * r)


def margins(phi: np.ndarray, theta: float, joint_max: np.ndarray) -> np.ndarray:
    """Joint-limit margins S_1..S_{n+1}; the domain D is where all are > 0. (n,) -> (n+1,).

    S_1 = phi_1 - theta (the paper prints theta - phi_1, negative on its own example),
    S_2 = pi - theta - |phi_1|, S_{i+1} = phimax_i - |phi_i| for i = 2..n (|.| = soft_abs).
    """
    a = soft_abs(phi)[0]
    s = np.empty(phi.shape[-1] + 1)
    s[0] = phi[0] - theta
    s[1] = np.pi - theta - a[0]
    s[2:] = joint_max - a[1:]
    return s


def margin_slopes(phi: np.ndarray) -> np.ndarray:
    """dS_k/dphi_j for the one joint j that S_k depends on. (n,) -> (n+1,).

    S_1 and S_2 depend on phi_1, S_{i+1} on phi_i; d|phi|/dphi = sign(phi), sign(0) = 0
    (smoothed within SOFT_ABS of 0).
    """
    return _slopes(soft_abs(phi))[0]


def _slopes(soft):
    """(dS_k/dphi, d2S_k/dphi2) from soft_abs's output. -> (n+1,), (n+1,)."""
    _, da, d2a = soft
    d = np.empty(da.shape[-1] + 1)
    d2 = np.empty(da.shape[-1] + 1)
    d[0], d2[0] = 1.0, 0.0
    d[1], d2[1] = -da[0], -d2a[0]
    d[2:], d2[2:] = -da[1:], -d2a[1:]
    return d, d2


def _fold(per_margin: np.ndarray) -> np.ndarray:
    """Sum per-margin quantities onto the joint each margin belongs to. (n+1,) -> (n,)."""
    out = per_margin[1:].copy()
    out[0] += per_margin[0]
    return out


def barrier_terms(model, phi: np.ndarray):
    """The joint-limit part of eq. (8) and its derivatives.

    Returns ``(T, t, dt)``: ``T = sum tau_k/S_k``, ``t_i = dT/dphi_i`` (n,) and the diagonal
    ``dt_i/dphi_i`` (n,) (T is separable: each S_k depends on one joint only).
    """
    s = margins(phi, model.theta, model.joint_max)
    ds, d2s = _slopes(soft_abs(phi))
    q = model.tau / s
    t = _fold(-q / s * ds)
    dt = _fold(2.0 * q / (s * s) * ds * ds - q / s * d2s)
    return float(np.sum(q)), t, dt


def lyapunov(model, p: int, phi: np.ndarray) -> float:
    """L_p(phi) of eq. (8); p = 1..h+1 (h+1 is the target)."""
    x = joint_positions(model.base, model.lengths, phi)[-1]
    c = 0.5 * float(np.sum((x - model.target) ** 2))
    a = 0.5 * float(np.sum((x - model.centers[p - 1]) ** 2))
    big_t = float(np.sum(model.tau / margins(phi, model.theta, model.joint_max)))
    if model.m:
        big_t += barrier(joint_positions(model.base, model.lengths, phi), model.obstacle_centers,
                         model.obstacle_radii, model.obstacle_beta)
    return c * (model.xi + model.eta[p - 1] * a + big_t)


def lyapunov_many(model, modes: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """L_p(phi) of eq. (8) for many samples at once: modes (k,) in 1..h+1, phi (k, n) -> (k,)."""
    phi = np.asarray(phi, float).reshape(len(modes), -1)
    x = end_effector(model.base, model.lengths, phi)
    idx = np.asarray(modes, int) - 1
    c = 0.5 * np.sum((x - model.target) ** 2, axis=1)
    a = 0.5 * np.sum((x - model.centers[idx]) ** 2, axis=1)
    s = np.empty((phi.shape[0], phi.shape[1] + 1))
    s[:, 0] = phi[:, 0] - model.theta
    ab = soft_abs(phi)[0]
    s[:, 1] = np.pi - model.theta - ab[:, 0]
    s[:, 2:] = model.joint_max - ab[:, 1:]
    big_t = np.sum(model.tau / s, axis=1)
    if model.m:
        pts = joint_positions(model.base, model.lengths, phi)
        big_t = big_t + np.array([barrier(pk, model.obstacle_centers, model.obstacle_radii, model.obstacle_beta)
                                  for pk in pts])
    return c * (model.xi + model.eta[idx] * a + big_t)


def joint_velocity_many(model, modes: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """v = -g dL_p/dphi (eqs. 11-12) at many samples at once, before any speed limit.

    modes (k,) in 1..h+1, phi (k, n) -> (k, n). Vectorised over samples (the result's
    diagnostics), the same formula as :func:`lyapunov_gradient`.
    """
    phi = np.asarray(phi, float).reshape(len(modes), -1)
    pts = joint_positions(model.base, model.lengths, phi)           # (k, n+1, 2)
    x = pts[:, -1, :]
    idx = np.asarray(modes, int) - 1
    r = x - model.target
    q = x - model.centers[idx]
    c = 0.5 * np.sum(r * r, axis=1)
    a = 0.5 * np.sum(q * q, axis=1)
    soft, da, d2a = soft_abs(phi)
    s = np.empty((phi.shape[0], phi.shape[1] + 1))
    s[:, 0] = phi[:, 0] - model.theta
    s[:, 1] = np.pi - model.theta - soft[:, 0]
    s[:, 2:] = model.joint_max - soft[:, 1:]
    ds = np.empty_like(s)
    ds[:, 0], ds[:, 1], ds[:, 2:] = 1.0, -da[:, 0], -da[:, 1:]
    qs = model.tau / s
    per = -qs / s * ds
    t = per[:, 1:].copy()
    t[:, 0] += per[:, 0]
    bracket = model.xi + model.eta[idx] * a + np.sum(qs, axis=1)
    f_obs = np.zeros_like(phi)
    if model.m:
        for k in range(phi.shape[0]):
            b, f_obs[k] = barrier_and_gradient(pts[k], model.obstacle_centers, model.obstacle_radii,
                                               model.obstacle_beta)
            bracket[k] += b
    grad_x = r * bracket[:, None] + (c * model.eta[idx])[:, None] * q
    rel = x[:, None, :] - pts[:, :-1, :]                           # X - P_{i-1}
    f = -rel[..., 1] * grad_x[:, None, 0] + rel[..., 0] * grad_x[:, None, 1] + c[:, None] * (t + f_obs)
    return -model.gain * f


def _parts(model, p: int, phi: np.ndarray):
    pts = joint_positions(model.base, model.lengths, phi)
    x = pts[-1]
    r = x - model.target        # grad C
    q = x - model.centers[p - 1]  # grad A_p
    c = 0.5 * float(r @ r)
    a = 0.5 * float(q @ q)
    big_t, t, dt = barrier_terms(model, phi)
    if model.m:  # obstacles (section 8): B joins T in the bracket, dB/dphi joins t
        big_b, b = barrier_and_gradient(pts, model.obstacle_centers, model.obstacle_radii, model.obstacle_beta)
        big_t, t = big_t + big_b, t + b
    eta = model.eta[p - 1]
    bracket = model.xi + eta * a + big_t
    grad_x = r * bracket + c * eta * q  # G = grad_X L_p
    return pts, r, q, c, eta, bracket, grad_x, t, dt


def lyapunov_gradient(model, p: int, phi: np.ndarray) -> np.ndarray:
    """f_ip = dL_p/dphi_i (eq. 11), exact and O(n). (n,) -> (n,).

    f_i = G . J_i + C t_i with G = grad_X L_p and J_i the lever of joint i (eq. 2).
    """
    pts, _, _, c, _, _, grad_x, t, _ = _parts(model, p, phi)
    return levers(pts) @ grad_x + c * t


def lyapunov_hessian(model, p: int, phi: np.ndarray) -> np.ndarray:
    """d^2 L_p / dphi_i dphi_j, exact (away from phi_i = 0 kinks). (n,) -> (n, n).

    Uses dJ_i/dphi_j = -(X - P_{max(i,j)-1}), so the curvature of the arm enters as the
    matrix W_ij = G . (X - P_{max(i,j)-1}). With obstacles, the second derivative of B is
    approximated by central differences of its exact gradient (the only inexact part; it is
    used as the solver Jacobian, which implicit methods tolerate being approximate).
    """
    pts, r, q, c, eta, bracket, grad_x, t, dt = _parts(model, p, phi)
    jac = levers(pts)                                   # (n, 2)
    hx = bracket * np.eye(2) + eta * (np.outer(r, q) + np.outer(q, r)) + c * eta * np.eye(2)
    rj = jac @ r                                        # (n,) grad C . J_i
    w = (pts[-1] - pts[:-1]) @ grad_x                   # (n,) w_m = G . (X - P_{m-1})
    idx = np.arange(phi.shape[-1])
    big_w = w[np.maximum.outer(idx, idx)]
    hess = jac @ hx @ jac.T + np.outer(rj, t) + np.outer(t, rj) - big_w
    hess[idx, idx] += c * dt
    if model.m:
        hess += c * barrier_hessian_fd(
            phi, lambda y: joint_positions(model.base, model.lengths, y),
            model.obstacle_centers, model.obstacle_radii, model.obstacle_beta)
    return hess


def joint_velocity(model, p: int, phi: np.ndarray) -> np.ndarray:
    """The velocity controller v_i = -g_i f_ip (eq. 12). (n,) -> (n,)."""
    return -model.gain * lyapunov_gradient(model, p, phi)
