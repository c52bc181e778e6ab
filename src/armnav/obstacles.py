"""Obstacle avoidance terms of the LbCS (MATH.md section 8), beyond the paper.

Every link i (the segment [P_{i-1}, P_i] of eq. 1) keeps clear of every obstacle k (a disk,
centre o_k, radius R_k = radius + safety) through the clearance function

    W_ik = (d_ik^2 - R_k^2) / 2,    d_ik = distance from o_k to link i's segment,

and the term ``B = sum_ik beta_k / W_ik``, added inside the bracket of L_p (eq. 8):
``L_p = C (xi + eta_p A_p + sum tau/S + B)``. L_p grows without bound as any W_ik -> 0+,
so a run that starts clear stays clear while dL_p/dt <= 0.

The point-segment distance is exact: the projection of o_k on the link's line is clamped
to the segment, ``s* = clamp((o - P_{i-1}) . u / l_i^2, 0, 1)``, ``q = P_{i-1} + s* u``.
Its gradient is exact too: d^2 = min_s |o - P_{i-1} - s u|^2 and the minimiser is unique,
so (Danskin) the derivative is that of |o - q|^2 with s* held fixed. Turning joint j <= i
rotates the whole link about P_{j-1} (the same rotation structure as the levers of eq. 2),
so dq/dphi_j = rot90(q - P_{j-1}) and

    dW_ik/dphi_j = cross(q - P_{j-1}, q - o_k)   for j <= i, 0 for j > i.

All functions are pure; m obstacles, n links. Costs are O(n m) with suffix sums.
"""

from __future__ import annotations

import numpy as np


def closest_points(points: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """Closest point of each link segment to each obstacle centre.

    points (..., n+1, 2) joint positions, centers (m, 2) -> (..., n, m, 2).
    """
    a = points[..., :-1, None, :]                 # (..., n, 1, 2) P_{i-1}
    u = (points[..., 1:, :] - points[..., :-1, :])[..., :, None, :]  # (..., n, 1, 2)
    uu = np.sum(u * u, axis=-1, keepdims=True)
    s = np.clip(np.sum((centers - a) * u, axis=-1, keepdims=True) / uu, 0.0, 1.0)
    return a + s * u


def distances(points: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """d_ik: distance from obstacle centre k to link i's segment. (..., n+1, 2) -> (..., n, m)."""
    q = closest_points(points, centers)
    return np.sqrt(np.sum((q - centers) ** 2, axis=-1))


def clearance_functions(points: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """W_ik = (d_ik^2 - R_k^2) / 2 (MATH.md section 8). (..., n+1, 2) -> (..., n, m)."""
    q = closest_points(points, centers)
    return 0.5 * (np.sum((q - centers) ** 2, axis=-1) - radii**2)


def barrier(points: np.ndarray, centers: np.ndarray, radii: np.ndarray, beta: np.ndarray) -> float:
    """B = sum_ik beta_k / W_ik, the obstacle part of the bracket of L_p. points (n+1, 2)."""
    if centers.shape[0] == 0:
        return 0.0
    return float(np.sum(beta / clearance_functions(points, centers, radii)))


def barrier_and_gradient(points: np.ndarray, centers: np.ndarray, radii: np.ndarray,
                         beta: np.ndarray) -> tuple[float, np.ndarray]:
    """B and its exact gradient dB/dphi (n,). points (n+1, 2), centers (m, 2).

    dB/dphi_j = sum_{i>=j, k} c_ik cross(q_ik - P_{j-1}, e_ik) with c_ik = -beta_k / W_ik^2,
    e_ik = q_ik - o_k; split as sum c cross(q, e) - cross(P_{j-1}, sum c e), two suffix sums.
    """
    n = points.shape[0] - 1
    if centers.shape[0] == 0:
        return 0.0, np.zeros(n)
    q = closest_points(points, centers)                      # (n, m, 2)
    e = q - centers                                          # (n, m, 2)
    w = 0.5 * (np.sum(e * e, axis=-1) - radii**2)            # (n, m)
    c = -beta / (w * w)                                      # (n, m)
    own = np.sum(c * (q[..., 0] * e[..., 1] - q[..., 1] * e[..., 0]), axis=1)   # (n,)
    ce = np.einsum("nm,nmd->nd", c, e)                       # (n, 2)
    own_s = np.cumsum(own[::-1])[::-1]                       # suffix sums over i >= j
    ce_s = np.cumsum(ce[::-1], axis=0)[::-1]
    pj = points[:-1]                                         # P_{j-1}, j = 1..n
    grad = own_s - (pj[:, 0] * ce_s[:, 1] - pj[:, 1] * ce_s[:, 0])
    return float(np.sum(beta / w)), grad


def barrier_hessian_fd(phi: np.ndarray, positions, centers, radii, beta, step: float = 1e-6) -> np.ndarray:
    """An approximate Hessian of B: central differences of the exact gradient. (n,) -> (n, n).

    ``positions(phi)`` gives the joint positions (n+1, 2). Used only in the solver Jacobian,
    which implicit methods tolerate being approximate; the gradient (the controller) is exact.
    The result is symmetrised.
    """
    n = phi.shape[0]
    out = np.empty((n, n))
    for j in range(n):
        dphi = np.zeros(n)
        dphi[j] = step
        gp = barrier_and_gradient(positions(phi + dphi), centers, radii, beta)[1]
        gm = barrier_and_gradient(positions(phi - dphi), centers, radii, beta)[1]
        out[:, j] = (gp - gm) / (2 * step)
    return 0.5 * (out + out.T)
