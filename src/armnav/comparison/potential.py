"""``potential-field``: gradient descent on an attractive plus Khatib's repulsive potential.

As in Khatib (1986), in joint space: v = -grad U(phi) with

    U = k_att |X - c_p|^2 / 2                                   (the pull toward the active disk)
      + sum_ik eta (1/rho_ik - 1/rho_0)^2 / 2   where rho_ik < rho_0  (links vs obstacles)
      + sum_j  eta_q (1/s_j - 1/s_0)^2 / 2      where s_j < s_0       (the joint box D)
      + sum_abik eta (1/rho_abik - 1/rho_0)^2 / 2  where < rho_0  (K >= 2: arm a's link i, arm b's
                                                    point k, rho = d - (r_a + r_b), MATH.md section 11)

rho_ik = d_ik - R_k the distance from link i to obstacle k's safety disk (its gradient by
Danskin, the closest point held fixed on its link), s_j a joint's distance to its limit (a
prismatic joint's in units of its stroke / pi, :func:`armnav.scenario.schema.state_scale`). The
gradients map through the transposed Jacobians (eq. 2's levers), as Khatib's forces do. The
scenario's switching rule picks c_p; :mod:`.stepping` integrates. Defaults (scaled by the
arm's length L, the longest arm's with several): k_att = 50 / L^2 per unit time, rho_0 = 0.1 L,
eta such that at rho = rho_0 / 4 the push matches the pull of a goal L / 2 away; s_0 = 0.2 rad
and eta_q likewise.
"""

from __future__ import annotations

import numpy as np

from .method import Method
from .stepping import run as step_run

NAME = "potential-field"
REQUIRES = ()
PULL = 50.0          # k_att L^2, 1 / time (the arm runs at its speed limit until close)
INFLUENCE = 0.1      # rho_0 / L
LIMIT_INFLUENCE = 0.2  # s_0, rad
SETTINGS = {"pull": "50 / L^2", "influence": "0.1 L", "limit_influence_rad": LIMIT_INFLUENCE,
            "repulsion": "matches the pull of a goal L/2 away at a quarter of the influence distance"}


def _weight(reach_pull, influence):
    """eta so that eta (1/r - 1/r0) / r^2 at r = r0 / 4 equals the pull k_att L / 2 (per unit lever)."""
    r = influence / 4.0
    return reach_pull / ((1.0 / r - 1.0 / influence) / (r * r))


def setup(ctx):
    return None


def _arm_field(ac, phi, pts, p, eta, eta_q, k_att, rho0):
    """-dU/dq_a of arm a's own terms: the pull to its active disk, its obstacles, its joint box."""
    arm, model = ac.arm, ac.model
    lo, hi = arm.box[:, 0], arm.box[:, 1]
    jac = arm.jacobian(pts)
    v = k_att * (jac.T @ (model.centers[p - 1] - pts[-1]))
    if arm.m:
        q, e, d = arm.link_gaps(pts)
        rho = d - arm.radii
        for i, k in zip(*np.nonzero(rho < rho0)):
            push = eta * (1.0 / rho[i, k] - 1.0 / rho0) / rho[i, k] ** 2
            v += push * (arm.point_jacobian(pts, i, q[i, k]).T @ (e[i, k] / d[i, k]))
    if arm.shapes is not None:   # issue 26's shapes: every pair of MATH.md section 12, rho = d - R
        d, r, g = arm.shapes.pairs(arm, pts)
        rho = d - r
        near = rho < rho0
        if np.any(near):
            v += (eta * (1.0 / rho[near] - 1.0 / rho0) / rho[near] ** 2) @ g[near]
    unit = arm.unit   # a prismatic joint's distance to its limit on the angles' scale
    for s, sign in ((phi - lo, 1.0), (hi - phi, -1.0)):
        s = s / unit
        near = s < LIMIT_INFLUENCE
        if np.any(near):
            v[near] += sign * eta_q * (1.0 / s[near] - 1.0 / LIMIT_INFLUENCE) / s[near] ** 2 / unit[near]
    return v


def run(ctx, phi0, deadline):
    geo = ctx.geometry
    big = max(ac.arm.reach for ac in ctx.arms)
    k_att = PULL / (big * big)
    rho0 = INFLUENCE * big
    eta = _weight(k_att * big / 2.0, rho0)
    eta_q = _weight(k_att * big / 2.0 * big, LIMIT_INFLUENCE)   # a joint's lever is ~L

    def command(phi, modes, pts):
        v = np.concatenate([_arm_field(ac, phi[s], pt, p, eta, eta_q, k_att, rho0)
                            for ac, s, pt, p in zip(ctx.arms, geo.slices, pts, modes)])
        # the arms push each other apart: rho = d - (r_a + r_b) for a's link i, b's point k (MATH.md
        # section 11), Khatib's repulsion on both (the closest point held on a's link, Danskin)
        for a, b, q, e, d, r in geo.pair_gaps(pts):
            rho = d - r
            which = np.nonzero(rho < rho0)
            if which[0].size:
                push = eta * (1.0 / rho[which] - 1.0 / rho0) / rho[which] ** 2 / d[which]   # along e / d
                v += push @ geo.pair_grads(pts, a, b, q, e, which)
        return v

    return step_run(ctx, phi0, command, deadline)


METHOD = Method(NAME, setup, run, requires=REQUIRES, settings=SETTINGS)
