"""The model of docs/MATH.md, written again from its text in plain NumPy, for the tests to check
armnav against: nothing here imports armnav. Section numbers are MATH.md's, equation numbers
the paper's. Slow and simple on purpose (loops over links and obstacles, no shared code with
src/armnav); values only: derivatives are the tests' central differences or written by hand
where a test says so.
"""

import math

import numpy as np

REVOLUTE, PRISMATIC = 0, 1
SOFT = 1e-9   # section 9: |phi| smoothed within 1e-9 rad of 0


def soft_abs(x):
    """Section 9: sqrt(x^2 + e^2) - e, e = 1e-9."""
    x = np.asarray(x, float)
    return np.sqrt(x * x + SOFT * SOFT) - SOFT


def positions(base, lengths, angles):
    """Eq. 1 (section 1): P_0 = b, P_i = P_{i-1} + l_i (cos Phi_i, sin Phi_i), Phi_i the sum of
    the relative angles up to i. -> (n + 1, 2)."""
    pts = [np.array(base, float)]
    heading = 0.0
    for length, angle in zip(lengths, angles):
        heading += angle
        pts.append(pts[-1] + length * np.array([math.cos(heading), math.sin(heading)]))
    return np.array(pts)


def chain_positions(base, types, fixed, q):
    """Section 10: a revolute joint's state is its relative angle (its length fixed), a
    prismatic joint's its length (its angle fixed)."""
    types, fixed, q = np.asarray(types), np.asarray(fixed, float), np.asarray(q, float)
    angles = np.where(types == PRISMATIC, fixed, q)
    lengths = np.where(types == PRISMATIC, q, fixed)
    return positions(base, lengths, angles)


def margins(q, theta, joint_max, types=None, length_limits=None):
    """The joint-limit functions S_k in chain order (sections 3, 9, 10): revolute joint 1
    phi_1 - theta and pi - theta - |phi_1|; revolute joint i >= 2 phimax_i - |phi_i|; a prismatic
    joint l_i - l_min_i and l_max_i - l_i. |.| is section 9's soft_abs."""
    q = np.asarray(q, float)
    types = np.zeros(q.size, int) if types is None else np.asarray(types)
    out = []
    for i, qi in enumerate(q):
        if types[i] == PRISMATIC:
            lo, hi = length_limits[i]
            out += [qi - lo, hi - qi]
        elif i == 0:
            out += [qi - theta, math.pi - theta - float(soft_abs(qi))]
        else:
            out.append(joint_max[i - 1] - float(soft_abs(qi)))
    return np.array(out)


def point_segment_distance(o, a, b):
    """The exact distance from point o to the segment [a, b] (section 9: d_ik)."""
    o, a, b = (np.asarray(v, float) for v in (o, a, b))
    u = b - a
    s = 0.0 if not u.any() else min(1.0, max(0.0, float(np.dot(o - a, u) / np.dot(u, u))))
    return float(np.linalg.norm(o - (a + s * u)))


def clearances(pts, centers, radii):
    """Section 9: W_ik = (d_ik^2 - R_k^2) / 2 for link i (P_{i-1} to P_i) and obstacle k, R_k
    its radius plus safety. -> (n, m)."""
    pts = np.asarray(pts, float)
    w = np.empty((len(pts) - 1, len(centers)))
    for i in range(len(pts) - 1):
        for k, (c, r) in enumerate(zip(centers, radii)):
            w[i, k] = 0.5 * (point_segment_distance(c, pts[i], pts[i + 1]) ** 2 - r * r)
    return w


def distances(pts, centers):
    """d_ik, the distance from obstacle centre k to link i. -> (n, m)."""
    return np.array([[point_segment_distance(c, pts[i], pts[i + 1]) for c in centers]
                     for i in range(len(pts) - 1)])


def lyapunov(x, p, centers, eta, xi, tau, s, w=(), beta=(), attractor="target", eps=0.0):
    """Eq. 8' (section 8: eq. 8 with the obstacle terms and their floor) and section 9's
    attractor: mode p (1-based) of landmarks centers[:-1] and the target centers[-1],
    L_p = F (xi + eta_p A_p + sum_k tau_k / S_k + B) + eps B,  B = sum_ik beta_k / W_ik,
    A_p = |X - c_p|^2 / 2 (eq. 6), F = C = |X - c_rho|^2 / 2 (eq. 7), or A_p under the landmark
    attractor. ``s`` the margins S_k, ``w`` the (n, m) clearances W_ik."""
    x = np.asarray(x, float)
    a_p = 0.5 * float(np.sum((x - np.asarray(centers[p - 1], float)) ** 2))
    c = 0.5 * float(np.sum((x - np.asarray(centers[-1], float)) ** 2))
    outer = a_p if attractor == "landmark" else c
    bracket = xi + eta[p - 1] * a_p + float(np.sum(np.broadcast_to(tau, np.shape(s)) / np.asarray(s)))
    w = np.asarray(w, float)
    big_b = float(np.sum(np.asarray(beta, float)[None, :] / w)) if w.size else 0.0
    return outer * (bracket + big_b) + eps * big_b


def model_lyapunov(model, p, q):
    """``lyapunov`` at q for the fields of an armnav Model (plain arrays read off it: lengths,
    centres, gains; none of its functions)."""
    types = getattr(model, "joint_types", None)
    types = np.zeros(len(q), int) if types is None else np.asarray(types)
    fixed = np.asarray(model.lengths, float)
    if np.any(types == PRISMATIC):   # a prismatic joint's fixed part is its angle
        fixed = np.where(types == PRISMATIC, model.fixed_angles, fixed)
    pts = chain_positions(model.base, types, fixed, q)
    s = margins(q, model.theta, model.joint_max, types, getattr(model, "length_limits", None))
    w = clearances(pts, model.obstacle_centers, model.obstacle_radii) if len(model.obstacle_centers) else ()
    eps = 0.01 * float(model.radii[-1]) ** 2 / 2   # section 8: a hundredth of F at the target's rim
    return lyapunov(pts[-1], p, model.centers, model.eta, model.xi, model.tau, s, w, model.obstacle_beta,
                    getattr(model, "attractor", "target"), eps)
