"""``cbf-qp``: a control-barrier-function QP on joint velocities, solved every control period.

As a user of a CBF-QP velocity controller (pink's barriers over pinocchio IK, say) sets it up:

    minimise   |v - v_nom|^2 / 2
    subject to dh_ik/dphi . v >= -gamma h_ik,   h_ik = d_ik^2 - (1.001 R_k)^2  (every link i, obstacle k)
               -gamma (phi - phi_lo) <= v <= gamma (phi_hi - phi)       (the joint box D)
               |v_i| <= vmax_i                                          (the speed limit)

with the nominal command v_nom = J^+ k (c_p - X) toward the active disk's centre (J^+ the
damped pseudo-inverse of eq. 2's Jacobian), the scenario's switching rule, and the step control
of :mod:`.stepping`. dh/dphi = 2 e_ik . dq_ik/dphi (Danskin, the closest point q_ik held fixed
on its link). v = 0 is feasible wherever the arm is clear and inside D, so the QP is infeasible
only once a discrete step has overshot a barrier: the row then says "QP infeasible".
"""

from __future__ import annotations

import numpy as np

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


def run(ctx, phi0, deadline):
    from qpsolvers import solve_qp
    from scipy.sparse import csc_matrix
    arm, model = ctx.arm, ctx.model
    lo, hi = arm.box[:, 0], arm.box[:, 1]
    vmax = ctx.vmax                  # the harness always sets a limit
    box = np.eye(arm.n)
    p_mat = csc_matrix(box)   # the form Clarabel takes (no conversion per step)

    def command(phi, p, pts):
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
        g = csc_matrix(np.vstack(rows))
        v = solve_qp(p_mat, -v_nom, g, np.concatenate(rhs), solver=SOLVER)
        if v is None:
            raise Failed("QP infeasible")
        return v

    return step_run(ctx, phi0, command, deadline)
