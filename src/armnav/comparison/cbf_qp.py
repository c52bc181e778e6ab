"""``cbf-qp``: a control-barrier-function QP on joint velocities, solved every control period.

As a user of a CBF-QP velocity controller (pink's barriers over pinocchio IK, say) sets it up:

    minimise   |v - v_nom|^2 / 2
    subject to dh_ik/dphi . v >= -gamma h_ik,   h_ik = d_ik^2 - (1.001 R_k)^2  (every link i, obstacle k)
               -gamma (phi - phi_lo) <= v <= gamma (phi_hi - phi)       (the joint box D)
               |v_i| <= vmax_i                                          (the speed limit)
               dh_s/dq . v >= -gamma h_s,  h_s = d - 1.001 R   (issue 26's shapes: every pair of
                         MATH.md section 12, a point against a segment, d its distance)
               dh_ab/dq . v >= -gamma h_ab,  h_ab = d^2 - (1.001 (r_a + r_b))^2   (K >= 2 arms:
                         every link of arm a against every point of arm b, MATH.md section 11)

with the nominal command v_nom = J^+ k (c_p - X) toward the active disk's centre (each arm its own) (J^+ the
damped pseudo-inverse of eq. 2's Jacobian), the scenario's switching rule, and the step control
of :mod:`.stepping`. dh/dphi = 2 e_ik . dq_ik/dphi (Danskin, the closest point q_ik held fixed
on its link). v = 0 is feasible wherever the arm is clear and inside D, so the QP is infeasible
only once a discrete step has overshot a barrier: the row then says "QP infeasible".
"""

from __future__ import annotations

import numpy as np

from .method import Method
from .stepping import Failed, run as step_run

NAME = "cbf-qp"
REQUIRES = ("qpsolvers", "clarabel")
GAIN = 5.0          # k of v_nom, 1 / time: the end effector closes on the centre at rate k
BARRIER_GAIN = 5.0  # gamma, 1 / time: how fast a barrier may be approached (gamma dt << 1)
DAMPING = 1e-3      # lambda of J^+ = J^T (J J^T + (lambda L)^2 I)^-1, L the arm's length
MARGIN = 1.001      # the barrier keeps 0.1% beyond R, so the solver's tolerance (~1e-8) is no contact
SOLVER = "clarabel"
SETTINGS = {"gain": GAIN, "barrier_margin": MARGIN, "barrier_gain": BARRIER_GAIN, "damping": DAMPING, "solver": SOLVER}


def setup(ctx):
    import qpsolvers
    if SOLVER not in qpsolvers.available_solvers:
        raise ImportError(SOLVER)
    from scipy.sparse import csc_matrix
    qpsolvers.solve_qp(csc_matrix(np.eye(2)), np.zeros(2), csc_matrix(np.eye(2)), np.ones(2), solver=SOLVER)


def _arm_rows(ac, phi, pts, p, vmax):
    """Arm a's own part: its nominal command, its joint box and its obstacle barriers (in its own
    columns): (v_nom, [rows], [rhs])."""
    arm, model = ac.arm, ac.model
    lo, hi = arm.box[:, 0], arm.box[:, 1]
    box = np.eye(arm.n)
    jac = arm.jacobian(pts)
    v_nom = arm.dls(jac, GAIN * (model.centers[p - 1] - pts[-1]), DAMPING)
    lb = np.maximum(-vmax, -BARRIER_GAIN * (phi - lo))
    ub = np.minimum(vmax, BARRIER_GAIN * (hi - phi))
    rows, rhs = [box, -box], [ub, -lb]          # the box as rows: qpsolvers' own conversion costs more
    if arm.m:
        q, e, d = arm.link_gaps(pts)
        grads = np.array([[2.0 * e[i, k] @ arm.point_jacobian(pts, i, q[i, k]) for k in range(arm.m)]
                          for i in range(arm.n)]).reshape(-1, arm.n)
        rows.append(-grads)
        rhs.append(BARRIER_GAIN * (d ** 2 - (MARGIN * arm.radii) ** 2).ravel())
    if arm.shapes is not None:   # polygons, walls, the box, the own links: h = d - 1.001 R per pair
        d, r, g = arm.shapes.pairs(arm, pts)
        rows.append(-g)
        rhs.append(BARRIER_GAIN * (d - MARGIN * r))
    return v_nom, rows, rhs


def pair_rows(geo, pts, vmax):
    """The arm-to-arm barriers (MATH.md section 11): for arm a's link i and arm b's point k,
    h = d^2 - (1.001 (r_a + r_b))^2 with dh/dq = 2 e . (dq_ik/dq_a, -dP^b_k/dq_b) (Danskin: the
    closest point held on its link). -> rows (m, n), rhs (m,) of rows v <= rhs. A pair whose
    constraint cannot bind within the speed limits is left out (exactly: |dh/dt| <= 2 d s, s the
    fastest the two points can close, sum_j vmax_j L over both arms' joints, below gamma h)."""
    rows, rhs = [np.zeros((0, geo.n))], [np.zeros(0)]
    close = [float(np.sum(vmax[s])) * arm.reach for s, arm in zip(geo.slices, geo.arms)]
    for a, b, q, e, d, r in geo.pair_gaps(pts):
        h = d ** 2 - (MARGIN * r) ** 2
        which = np.nonzero(2.0 * d * (close[a] + close[b]) >= BARRIER_GAIN * h)
        rows.append(-2.0 * geo.pair_grads(pts, a, b, q, e, which))
        rhs.append(BARRIER_GAIN * h[which])
    return np.vstack(rows), np.concatenate(rhs)


def run(ctx, phi0, deadline):
    from qpsolvers import solve_qp
    from scipy.sparse import csc_matrix, block_diag
    geo = ctx.geometry
    p_mat = csc_matrix(np.eye(geo.n))   # the form Clarabel takes (no conversion per step)

    def command(phi, modes, pts):
        parts = [_arm_rows(ac, phi[s], pt, p, ctx.vmax[s])
                 for ac, s, pt, p in zip(ctx.arms, geo.slices, pts, modes)]
        v_nom = np.concatenate([v for v, _, _ in parts])
        if geo.k == 1:
            g, h = np.vstack(parts[0][1]), np.concatenate(parts[0][2])
        else:   # each arm's rows in its own columns, then the pairs'
            g = block_diag([np.vstack(rows) for _, rows, _ in parts]).toarray()
            h = np.concatenate([np.concatenate(rhs) for _, _, rhs in parts])
            pr, ph = pair_rows(geo, pts, ctx.vmax)
            g, h = np.vstack([g, pr]), np.concatenate([h, ph])
        v = solve_qp(p_mat, -v_nom, csc_matrix(g), h, solver=SOLVER)
        if v is None:
            raise Failed("QP infeasible")
        return v

    return step_run(ctx, phi0, command, deadline)


METHOD = Method(NAME, setup, run, requires=REQUIRES, settings=SETTINGS)
