"""MATH.md sections 3, 8 (eq. 8'), 10 and 12 for issue 26's geometry, as tests/mathref.py is for
the rest: L_p written out from the page's text alone, in plain NumPy (nothing here imports
armnav): the polygons', walls', workspace box's and self-collision's barriers with the range
psi, the angle ranges' box form, the disks of section 9, a prismatic joint's length. Every
function works on complex numbers too, so that its gradient comes from the complex step
(d f/dq_j = Im f(q + i h e_j) / h, exact to rounding, no truncation error): comparisons on
branches (clamps, minima, the cut-off) use the real part."""

import numpy as np

SOFT_E = 1e-9   # section 9's smoothing of |phi|


def psi(w, wc):
    """Section 12's barrier with a range: (1 - W/W_c)^3 / W below W_c, 0 beyond; 1/W without."""
    if not np.isfinite(wc):
        return 1.0 / w
    if w.real >= wc:
        return 0.0 * w
    z = 1.0 - w / wc
    return z ** 3 / w


def d2_point_segment(p, a, b):
    """Squared distance from p to the segment [a, b] (complex-step safe)."""
    u = b - a
    s = np.dot(p - a, u) / np.dot(u, u)
    if s.real < 0:
        s = 0.0 * s
    elif s.real > 1:
        s = 1.0 + 0.0 * s
    e = p - a - s * u
    return np.dot(e, e)


def d2_point_polygon(p, verts):
    """Squared distance from a point outside a convex polygon: the nearest edge's."""
    m = len(verts)
    best = None
    for j in range(m):
        d2 = d2_point_segment(p, verts[j], verts[(j + 1) % m])
        if best is None or d2.real < best.real:
            best = d2
    return best


def joint_points(base, types, fixed, lengths, q):
    """P_0..P_n of eq. (1); a prismatic joint's state is its length at its fixed angle (sec. 10)."""
    heading = 0.0 * q[0]
    pts = [np.array(base, dtype=q.dtype)]
    for i, t in enumerate(types):
        ang, ln = (q[i], lengths[i]) if t == "revolute" else (fixed[i], q[i])
        heading = heading + ang
        pts.append(pts[-1] + ln * np.array([np.cos(heading), np.sin(heading)]))
    return pts


def world_barrier(pts, world, rho):
    """B's geometric part (section 12) for one arm's joint points."""
    n = len(pts) - 1
    links = [(pts[i], pts[i + 1]) for i in range(n)]
    total = 0.0 * pts[1][0]
    shapes = [(v, r, b) for v, r, b in world["polygons"]] + [(s, r, b) for s, r, b in world["walls"]]
    for verts, safety, beta in shapes:
        wc = ((safety + rho) ** 2 - safety ** 2) / 2
        for k in range(1, n + 1):    # every joint P_1..P_n against the shape
            d2 = d2_point_polygon(pts[k], verts) if len(verts) > 2 else d2_point_segment(pts[k], *verts)
            total = total + beta * psi((d2 - safety ** 2) / 2, wc)
        for v in verts:              # every vertex (a wall's end) against every link
            for a, b in links:
                total = total + beta * psi((d2_point_segment(v, a, b) - safety ** 2) / 2, wc)
    if world.get("bounds") is not None:
        (x0, x1), (y0, y1) = world["bounds"]
        beta = world["bounds_beta"]
        for k in range(1, n + 1):
            x, y = pts[k]
            for w in (x - x0, x1 - x, y - y0, y1 - y):   # R = 0: the box has no safety
                total = total + beta * psi(w, rho)         # W_c = rho for the linear W
    if world.get("self_collision"):
        r2 = 2 * world["link_radius"]
        rs = world.get("self_rho", rho)   # the self pairs' own range (one mean link, as the others')
        wc = ((r2 + rs) ** 2 - r2 ** 2) / 2
        for j in range(1, n + 1):    # link j = [P_{j-1}, P_j]
            ks = list(range(1, j - 1)) + list(range(j + 1, n))
            if j >= 3:
                ks.append(0)
            if j <= n - 2:
                ks.append(n)
            for k in ks:
                d2 = d2_point_segment(pts[k], pts[j - 1], pts[j])
                total = total + world["self_beta"] * psi((d2 - r2 ** 2) / 2, wc)
    return total


def disk_barrier(pts, disks):
    """Section 8/9's disks: beta / W_ik, W = (d^2 - (r + safety)^2) / 2, per link."""
    total = 0.0 * pts[1][0]
    for c, rad, beta in disks:
        c = np.asarray(c, float)
        for i in range(len(pts) - 1):
            total = total + beta / ((d2_point_segment(c, pts[i], pts[i + 1]) - rad ** 2) / 2)
    return total


def soft_abs(x):
    return np.sqrt(x * x + SOFT_E ** 2) - SOFT_E


def joint_barrier(q, arm, tau):
    """sum tau / S: the box form of section 12 with angle_limits, else section 3's margins;
    a prismatic joint's l - min, max - l (section 10)."""
    total = 0.0 * q[0]
    rev = [i for i, t in enumerate(arm["types"]) if t == "revolute"]
    pri = [i for i, t in enumerate(arm["types"]) if t != "revolute"]
    if arm.get("angle_limits") is not None:
        for (lo, hi), i in zip(arm["angle_limits"], rev):
            total = total + tau / (q[i] - lo) + tau / (hi - q[i])
    else:
        th, pm = arm["theta"], arm["joint_max"]
        if 0 in rev:
            total = total + tau / (q[0] - th) + tau / (np.pi - th - soft_abs(q[0]))
        for i in rev:
            if i:
                total = total + tau / (pm - soft_abs(q[i]))
    for (lo, hi), i in zip(arm.get("length_limits", []), pri):
        total = total + tau / (q[i] - lo) + tau / (hi - q[i])
    return total


def lyapunov(q, arm, world, control, mode_center, mode_eta, target, target_radius):
    """Eq. (8') with F = |X - target|^2 / 2 (attractor "target"), A_p = |X - c_p|^2 / 2."""
    pts = joint_points(arm["base"], arm["types"], arm["fixed"], arm["lengths"], q)
    x = pts[-1]
    f = np.dot(x - target, x - target) / 2
    a = np.dot(x - mode_center, x - mode_center) / 2
    b = disk_barrier(pts, world["disks"]) + world_barrier(pts, world, world["rho"])
    eps = 0.01 * target_radius ** 2 / 2
    return f * (control["xi"] + mode_eta * a + joint_barrier(q, arm, control["tau"]) + b) + eps * b


def gradient(fun, q, h=1e-30):
    """The complex-step gradient of fun at the real point q."""
    out = np.empty(q.size)
    for j in range(q.size):
        z = q.astype(complex)
        z[j] += 1j * h
        out[j] = fun(z).imag / h
    return out


# -- geometry for the domain (real numbers only) ------------------------------------------------------

def _cross(o, a, b):
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def segments_cross(a, b, c, d):
    d1, d2, d3, d4 = _cross(a, b, c), _cross(a, b, d), _cross(c, d, a), _cross(c, d, b)
    return d1 * d2 < 0 and d3 * d4 < 0


def inside_convex(p, verts):
    s = [_cross(verts[j], verts[(j + 1) % len(verts)], p) for j in range(len(verts))]
    return all(v > 0 for v in s) or all(v < 0 for v in s)
