"""Lyapunov functions of the LbCS (paper Sec. IV, eqs. 6-12): the NumPy-facing functions.

``L_p = F_p (xi + eta_p A_p + sum_k tau_k / S_k [+ B + ...])`` (8) with ``A_p = |X - c_p|^2 / 2``
(6), ``F_p = |X - a_p|^2 / 2`` (a_p the target, eq. 7's C, or landmark p with
``attractor = "landmark"``) and the joint-space terms of :data:`armnav.terms.TERMS` (the
joint-limit margins S_k of MATH.md section 3, the obstacle barriers of section 8).
The math is written once, in :mod:`armnav.terms.compose` and the term modules, as numba
functions over flat arrays; these wrappers take a :class:`~armnav.run.model.Model`, the mode p
(1..h+1) and the joint angles phi (n,), and call the same functions the compiled kernel
does. Costs are O(n) (plus the terms'), except the Hessian, which is O(n^2).

The ``*_many`` functions hold signals while their compiled code runs (a Ctrl-C there used to
crash the process: :mod:`armnav.support.signal_guard`); the per-state ones are called in
hot loops and do not (~40 us each): simulate() holds signals for a whole run, and a caller
that loops over them outside it should hold signals around its loop.
"""

from __future__ import annotations

import numpy as np

from ..support.signal_guard import guarded
from ..terms import joint_limits
from ..terms.joint_limits import SOFT_ABS  # noqa: F401  (re-exported)


def soft_abs(phi):
    """sqrt(phi^2 + e^2) - e, e = SOFT_ABS; its derivative and second derivative (elementwise)."""
    r = np.sqrt(phi * phi + SOFT_ABS * SOFT_ABS)
    return r - SOFT_ABS, phi / r, SOFT_ABS * SOFT_ABS / (r * r * r)


def margins(phi: np.ndarray, theta: float, joint_max: np.ndarray) -> np.ndarray:
    """Joint-limit margins S_1..S_{n+1} of an all-revolute arm; the domain D is where all are
    > 0. (n,) -> (n+1,). (Any chain: :func:`joint_margins`.)

    S_1 = phi_1 - theta (the paper prints theta - phi_1, negative on its own example),
    S_2 = pi - theta - |phi_1|, S_{i+1} = phimax_i - |phi_i| for i = 2..n (|.| = soft_abs).
    """
    from types import SimpleNamespace
    phi = np.ascontiguousarray(phi, dtype=float)
    n = phi.shape[-1]
    arm = SimpleNamespace(n=n, all_revolute=True, prismatic=np.zeros(n, bool), tau=np.zeros(n + 1), theta=float(theta),
                          joint_max=np.broadcast_to(np.asarray(joint_max, float), (n - 1,)), length_limits=None)
    out = np.empty(2 * n + 1)
    k = joint_limits.margins(phi, joint_limits.pack(arm), 0, out)[1]
    return out[:k]


def joint_margins(model, q: np.ndarray) -> np.ndarray:
    """Every joint-limit margin S_k of the model's chain at the states q (n,), in chain order
    (names: ``terms.joint_limits.margin_names``), as the integrators enforce them. -> (count,)."""
    q = np.ascontiguousarray(q, dtype=float)
    out = np.empty(2 * model.n + 1)
    k = joint_limits.margins(q, joint_limits.pack(model), 0, out)[1]
    return out[:k]


@guarded   # compiled code inside: signals held (integrators/signal_guard.py)
def margins_min_many(model, phi: np.ndarray) -> np.ndarray:
    """min_k S_k at every row of phi (k, n) -> (k,)."""
    tp = joint_limits.pack(model)
    return joint_limits.margins_min_many(np.ascontiguousarray(phi, dtype=float), tp)


@guarded
def margins_many(model, phi: np.ndarray) -> np.ndarray:
    """Every margin S_k at every row of phi (k, n) -> (k, count)."""
    tp = joint_limits.pack(model)
    return joint_limits.margins_many(np.ascontiguousarray(phi, dtype=float), tp, joint_limits.count(model))


def _args(model, p):
    tp, toff = model.term_params
    return model.math.mode_params(model, p), model.fixed, model.jt, tp, toff


def lyapunov(model, p: int, phi: np.ndarray, t: float = 0.0) -> float:
    """L_p(q) of eq. (8) at the joint states q (angles, lengths); p = 1..h+1 (h+1 is the target)."""
    return float(model.math.value_at(float(t), np.ascontiguousarray(phi, dtype=float), *_args(model, p))[0])


def domain_margin(model, p: int, phi: np.ndarray, t: float = 0.0) -> float:
    """The smallest of every term's margins (S_k, W_ik, ...) at q: > 0 inside the domain."""
    return float(model.math.value_at(float(t), np.ascontiguousarray(phi, dtype=float), *_args(model, p))[1])


def lyapunov_gradient(model, p: int, phi: np.ndarray, t: float = 0.0) -> np.ndarray:
    """f_ip = dL_p/dq_i (eq. 11), exact. (n,) -> (n,).

    f_i = G . J_i + F r_i with G = grad_X L_p, J_i = dX/dq_i (the lever of eq. 2, or a
    prismatic link's unit vector) and r the gradient of the bracket's terms.
    """
    return model.math.gradient_at(float(t), np.ascontiguousarray(phi, dtype=float), *_args(model, p))


def lyapunov_hessian(model, p: int, phi: np.ndarray, t: float = 0.0) -> np.ndarray:
    """d^2 L_p / dq_i dq_j, exact (away from the clamps of an obstacle's closest point,
    where it jumps). (n,) -> (n, n). See :mod:`armnav.terms.compose` for the formula."""
    return model.math.hessian_at(float(t), np.ascontiguousarray(phi, dtype=float), *_args(model, p))


def joint_velocity(model, p: int, phi: np.ndarray, t: float = 0.0) -> np.ndarray:
    """The velocity controller v_i = -g_i f_ip (eq. 12). (n,) -> (n,)."""
    return -model.gain * lyapunov_gradient(model, p, phi, t)


def _many(model, modes, phi, t):
    modes = np.asarray(modes, int)
    phi = np.ascontiguousarray(np.asarray(phi, float).reshape(modes.size, -1))
    ts = np.ascontiguousarray(np.broadcast_to(np.asarray(0.0 if t is None else t, float), modes.shape))
    table = np.array([model.math.mode_params(model, p) for p in range(1, model.h + 2)])
    tp, toff = model.term_params
    return ts.reshape(-1), phi, np.ascontiguousarray(table[modes.reshape(-1) - 1]), model.fixed, model.jt, tp, toff


@guarded   # compiled code inside: signals held (integrators/signal_guard.py)
def lyapunov_many(model, modes: np.ndarray, phi: np.ndarray, t=None) -> np.ndarray:
    """L_p(phi) of eq. (8) for many samples at once: modes (k,) in 1..h+1, phi (k, n), t (k,)
    or one time (default 0: only a moving obstacle makes L_p depend on it) -> (k,)."""
    return model.math.values_many(*_many(model, modes, phi, t))


@guarded   # compiled code inside: signals held (integrators/signal_guard.py)
def joint_velocity_many(model, modes: np.ndarray, phi: np.ndarray, t=None) -> np.ndarray:
    """v = -g dL_p/dphi (eqs. 11-12) at many samples at once, before any speed limit.

    modes (k,) in 1..h+1, phi (k, n), t (k,) or one time (default 0) -> (k, n).
    """
    return -model.gain * model.math.gradients_many(*_many(model, modes, phi, t))
