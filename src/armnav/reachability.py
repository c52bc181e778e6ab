"""What the arm can reach within its joint limits (MATH.md section 3: theta < phi_1 < pi - theta,
|phi_i| < phimax_i), not only within the annulus of its lengths.

A disk is *reachable* when some pose in D puts the end effector inside it. Two one-sided tools:

- :func:`witness` looks for such a pose by bounded least squares on eq. (1) from a few
  starts (exact Jacobian, eq. 2); a pose found proves the disk reachable.
- :func:`prove_unreachable` is a branch and bound over boxes of joint angles: over a box the
  end effector lies in a disk (each link's tip, with its heading in an interval, lies on an
  arc; the arcs' enclosing disks add up), so a box whose disk misses the target disk is
  discarded. When every box is discarded, no pose in the closure of D reaches the disk: a proof.

:func:`classify` combines them: ``"reachable"``, ``"unreachable"`` (proven) or ``"unknown"``
(neither within the work caps), so a caller can refuse what is decidable before any run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .chain import require_revolute
from .kinematics import joint_positions, levers
from .scenario import Scenario, joint_box as arm_joint_box
from .switching import disk_gap

MAX_BOXES = 50_000       # boxes examined by one proof before it gives up ("unknown"; ~1 s)
WITNESS_STARTS = 12      # least-squares starts before the proof is tried


def joint_box(scenario: Scenario) -> np.ndarray:
    """(n, 2) closed ranges of the joint angles (:func:`armnav.scenario.joint_box` of its arm)."""
    require_revolute(scenario, "the reachability proof")
    return arm_joint_box(scenario.arm)


def _inside(box: np.ndarray, inset: float) -> np.ndarray:
    """The box shrunk by ``inset`` (but never past its middle)."""
    mid = box.mean(axis=1)
    half = np.maximum((box[:, 1] - box[:, 0]) / 2 - inset, 0.0)
    return np.stack([mid - half, mid + half], axis=1)


def _projected_lm(base, lengths, c, starts, lo, hi, iterations=60, goal=0.0):
    """Damped least squares on eq. (1) from many starts at once, each step clipped to the box,
    until one start is within ``goal`` of c. starts (k, n) -> poses (k, n), distances |X - c| (k,)."""
    phi = np.clip(starts, lo, hi)
    for _ in range(iterations):
        pts = joint_positions(base, lengths, phi)              # (k, n+1, 2)
        e = pts[:, -1] - c                                      # (k, 2)
        if np.any(np.hypot(e[:, 0], e[:, 1]) < goal):
            break
        rel = pts[:, -1:, :] - pts[:, :-1, :]
        jac = np.stack([-rel[..., 1], rel[..., 0]], axis=-1)    # (k, n, 2): J_i, eq. (2)
        m = np.einsum("kni,knj->kij", jac, jac)
        m += (1e-3 * np.trace(m, axis1=1, axis2=2) + 1e-12)[:, None, None] * np.eye(2)
        y = np.linalg.solve(m, e[..., None])[..., 0]
        phi = np.clip(phi - np.einsum("kni,ki->kn", jac, y), lo, hi)
    x = joint_positions(base, lengths, phi)[:, -1]
    return phi, np.hypot(*(x - c).T)


def witness(scenario: Scenario, center, radius: float, *, starts=WITNESS_STARTS, seed=0,
            inset: float = 1e-3, extra_starts=(), polish: bool = True) -> np.ndarray | None:
    """A pose phi (n,) strictly inside D, each angle at least ``inset`` from its limits, whose end
    effector lies within half the radius of the disk's centre (well inside, so that a
    controller's path can enter it), or None if the starts found none.

    The starts: the given ``extra_starts``, the scenario's initial pose, the middle of the
    box, then seeded uniform poses; all at once by damped least squares clipped to the box,
    then, if none got there and ``polish``, SciPy's bounded least squares from the same starts.
    """
    require_revolute(scenario, "the reachability proof")
    arm = scenario.arm
    base, lengths = np.array(arm.base, float), np.array(arm.lengths, float)
    c = np.asarray(center, float)
    box = _inside(joint_box(scenario), inset)
    lo, hi = box[:, 0], box[:, 1]
    if np.any(hi <= lo):
        return None
    rng = np.random.default_rng(seed)
    guesses = [np.asarray(g, float) for g in extra_starts]
    guesses += [np.array(arm.initial_angles, float), box.mean(axis=1)]
    guesses += [rng.uniform(lo, hi) for _ in range(max(0, starts - len(guesses)))]
    goal = 0.5 * radius
    phi, dist = _projected_lm(base, lengths, c, np.array(guesses), lo, hi, goal=goal)
    if np.any(dist < goal):
        return phi[int(np.argmax(dist < goal))]
    if not polish:
        return None
    from scipy.optimize import least_squares

    def residual(q):
        return joint_positions(base, lengths, q)[-1] - c

    def jac(q):
        return levers(joint_positions(base, lengths, q)).T      # (2, n), eq. (2)

    for g in guesses:
        sol = least_squares(residual, np.clip(g, lo, hi), jac=jac, bounds=(lo, hi), xtol=1e-12, ftol=1e-12,
                            gtol=1e-12, max_nfev=200)
        q = np.clip(sol.x, lo, hi)
        if np.hypot(*residual(q)) < goal:
            return q
    return None


def comfortable_poses(scenario: Scenario, center, radius: float, *, count: int = 3, starts: int = 24,
                      seed=0, inset: float = 1e-3) -> list[np.ndarray]:
    """Up to ``count`` distinct poses in D (each angle ``inset`` inside its limits) that put the end
    effector within half the radius of the disk's centre, farthest from the joint limits first
    (largest smallest distance of an angle to its limit)."""
    require_revolute(scenario, "the reachability proof")
    arm = scenario.arm
    base, lengths = np.array(arm.base, float), np.array(arm.lengths, float)
    box = _inside(joint_box(scenario), inset)
    lo, hi = box[:, 0], box[:, 1]
    if np.any(hi <= lo):
        return []
    rng = np.random.default_rng(seed)
    guesses = np.vstack([box.mean(axis=1), rng.uniform(lo, hi, (starts - 1, len(lo)))])
    phi, dist = _projected_lm(base, lengths, np.asarray(center, float), guesses, lo, hi, iterations=80)
    ok = phi[dist < 0.5 * radius]
    margin = np.min(np.minimum(ok - lo, hi - ok), axis=1)
    out: list[np.ndarray] = []
    for i in np.argsort(-margin):
        if not any(np.max(np.abs(ok[i] - q)) < 0.3 for q in out):
            out.append(ok[i])
        if len(out) == count:
            break
    return out


def _enclosing(lengths, heading_lo, heading_hi):
    """Per link: centre (k, n, 2) and radius (k, n) of a disk holding the arc l u(Phi),
    Phi in [lo, hi] (half-width w: centre l cos(w) u(mid), radius l sin(w); w >= pi/2: 0, l)."""
    w = (heading_hi - heading_lo) / 2
    mid = (heading_hi + heading_lo) / 2
    wide = w >= math.pi / 2
    scale = np.where(wide, 0.0, np.cos(w)) * lengths
    rad = np.where(wide, 1.0, np.sin(w)) * lengths
    return np.stack([scale * np.cos(mid), scale * np.sin(mid)], axis=-1), rad


def _sector_distance(q, r0, r1, a0, a1):
    """Distance from points q (k, 2) to the annular sectors {r u(a): r in [r0, r1], a in [a0, a1]}
    (k,) each; a span of 2 pi or more is the whole annulus."""
    d = np.hypot(q[:, 0], q[:, 1])
    radial = np.maximum.reduce([np.zeros_like(d), r0 - d, d - r1])
    gamma = np.arctan2(q[:, 1], q[:, 0])
    inside = ((gamma - a0) % (2 * math.pi) <= (a1 - a0)) | (a1 - a0 >= 2 * math.pi)
    best = np.full_like(d, np.inf)
    for edge in (a0, a1):
        u = np.stack([np.cos(edge), np.sin(edge)], axis=-1)
        t = np.clip(np.sum(q * u, axis=1), r0, r1)
        best = np.minimum(best, np.hypot(*(q - t[:, None] * u).T))
    return np.where(inside, radial, best)


FULL = 4 * math.pi      # an angular span this wide stands for "every angle"


def _in_span(angle, a0, a1):
    return ((angle - a0) % (2 * math.pi) <= (a1 - a0)) | (a1 - a0 >= 2 * math.pi)


def _shifted(length, r0, r1, a0, a1):
    """Polar bounds (r0, r1, a0, a1) of the sets l e_x + S, S = {r u(a): r in [r0, r1], a in [a0, a1]}
    (all arrays (k,)): the radii are the distances from z = -l e_x to S, the angles those of
    S seen from z; the extremes are at corners, at the outer arc's point on the x axis (the
    largest distance) and at the arcs' tangent points from z (the extreme angles)."""
    k = r0.shape[0]
    z = np.zeros((k, 2))
    z[:, 0] = -length
    lo = _sector_distance(z, r0, r1, a0, a1)           # |l e_x + s| = |s - z|
    corners = [(r, a) for r in (r0, r1) for a in (a0, a1)]
    pts = [np.stack([r * np.cos(a), r * np.sin(a)], axis=-1) for r, a in corners]
    d_corner = np.max([np.hypot(*(p - z).T) for p in pts], axis=0)
    hi = np.where(_in_span(0.0, a0, a1), r1 + length, d_corner)
    # angles seen from z, relative to the direction of the sector's middle
    mid_r, mid_a = (r0 + r1) / 2, np.where(a1 - a0 >= 2 * math.pi, 0.0, (a0 + a1) / 2)
    ref = np.arctan2(mid_r * np.sin(mid_a), mid_r * np.cos(mid_a) + length)
    rel = [np.arctan2(*(np.stack([(p - z)[:, 1], (p - z)[:, 0]]))) - ref for p in pts]
    valid = [np.ones(k, bool)] * 4
    for rho in (r0, r1):
        c = np.clip(rho / length, -1.0, 1.0)
        for sgn in (1.0, -1.0):
            ang = math.pi + sgn * np.arccos(c)             # tangent point from z on the circle of radius rho
            tp = np.stack([rho * np.cos(ang), rho * np.sin(ang)], axis=-1)
            rel.append(np.arctan2((tp - z)[:, 1], (tp - z)[:, 0]) - ref)
            valid.append((rho < length) & _in_span(ang, a0, a1))
    rel = (np.array(rel) + math.pi) % (2 * math.pi) - math.pi
    valid = np.array(valid)
    big = np.where(valid, rel, -np.inf).max(axis=0)
    small = np.where(valid, rel, np.inf).min(axis=0)
    # z inside S, or S around z (its angles seen from z wrap): every angle
    around = (a1 - a0 >= 2 * math.pi) & (length < r1)
    full = (lo <= 0) | around | (big > 0.45 * math.pi) | (small < -0.45 * math.pi)
    return lo, hi, np.where(full, 0.0, ref + small), np.where(full, FULL, ref + big)


ARC_SAMPLES = 33


def _bound_gap(boxes, lengths, q):
    """Lower bound on |X - base - q| over each box of joint angles (k, n, 2) -> (k,).

    From the tip inwards: the sub-arm of links i..n, seen from joint i in the frame of link
    i-1, lies in an annular sector (radii and angles); adding link i and turning joint i over
    its interval gives the sector of links i-1..n. For the first joint, exactly: X - base =
    Rot(phi_1) (l_1 e_x + W_2), so the distance from q is that of Rot(-phi_1) q - l_1 e_x to
    the sector W_2, over phi_1's interval: sampled, minus |q| times half the spacing (the
    distance is |q|-Lipschitz in phi_1).
    """
    k, n = boxes.shape[0], boxes.shape[1]
    if n == 1:
        r0 = r1 = np.zeros(k)
        a0, a1 = np.zeros(k), np.full(k, FULL)
    else:
        r0 = r1 = np.full(k, float(lengths[-1]))
        a0, a1 = boxes[:, -1, 0].copy(), boxes[:, -1, 1].copy()
    for i in range(n - 2, 0, -1):
        r0, r1, b0, b1 = _shifted(float(lengths[i]), r0, r1, a0, a1)
        full = b1 - b0 >= 2 * math.pi
        a0 = np.where(full, 0.0, b0 + boxes[:, i, 0])
        a1 = np.where(full, FULL, b1 + boxes[:, i, 1])
    m = ARC_SAMPLES
    s = np.linspace(0.0, 1.0, m)
    phi1 = boxes[:, 0, 0, None] + s * (boxes[:, 0, 1] - boxes[:, 0, 0])[:, None]       # (k, m)
    c, sn = np.cos(phi1), np.sin(phi1)
    w = np.stack([c * q[0] + sn * q[1] - float(lengths[0]), -sn * q[0] + c * q[1]], axis=-1)  # (k, m, 2)
    rep = [np.repeat(v, m) for v in (r0, r1, a0, a1)]
    dist = _sector_distance(w.reshape(-1, 2), *rep).reshape(k, m).min(axis=1)
    slack = float(np.hypot(*q)) * (boxes[:, 0, 1] - boxes[:, 0, 0]) / (2 * (m - 1))
    return np.maximum(dist - slack, 0.0)


def prove_unreachable(scenario: Scenario, center, radius: float, *, max_boxes: int = MAX_BOXES,
                      deadline: float | None = None) -> bool | None:
    """True if no pose in the closure of D puts the end effector inside the disk (proven);
    False if a pose is found that does; None if ``max_boxes`` boxes, or the time up to
    ``deadline`` (a ``time.perf_counter()`` value), did not decide it."""
    import time
    require_revolute(scenario, "the reachability proof")
    arm = scenario.arm
    base, lengths = np.array(arm.base, float), np.array(arm.lengths, float)
    c = np.asarray(center, float)
    q = c - base
    tail = np.cumsum(lengths[::-1])[::-1]          # sum_{j >= i} l_j: how much a joint's turn moves X
    boxes = joint_box(scenario)[None]               # (k, n, 2)
    seen = 0
    while boxes.shape[0]:
        seen += boxes.shape[0]
        if seen > max_boxes or (deadline is not None and time.perf_counter() > deadline):
            return None
        boxes = boxes[_bound_gap(boxes, lengths, q) < radius]
        if not boxes.shape[0]:
            return True
        mids = boxes.mean(axis=2)
        x_mid = joint_positions(base, lengths, mids)[:, -1]
        if np.any(disk_gap(x_mid.T, c, radius) < 0):
            return False
        width = boxes[..., 1] - boxes[..., 0]
        split = np.argmax(width * tail, axis=1)
        idx = np.arange(boxes.shape[0])
        cut = mids[idx, split]
        left, right = boxes.copy(), boxes.copy()
        left[idx, split, 1] = cut
        right[idx, split, 0] = cut
        boxes = np.concatenate([left, right])
    return True


@dataclass(frozen=True)
class Reach:
    """Whether one disk of a scenario is reachable within the joint limits."""

    label: str            # "LM3", "a1" or "target"
    center: tuple[float, float]
    radius: float
    verdict: str          # "reachable" | "unreachable" | "unknown"
    pose: tuple[float, ...] | None = None   # a witness pose when reachable

    def sentence(self) -> str:
        where = f"`{self.label}` (centre {list(self.center)!r}, radius {self.radius:g})"
        if self.verdict == "unreachable":
            return (f"{where} cannot be reached within the joint limits: no pose with theta < phi_1 < "
                    f"pi - theta and |phi_i| <= phimax_i puts the end effector in its disk")
        if self.verdict == "unknown":
            return (f"{where} may be unreachable within the joint limits: no pose that reaches it was "
                    f"found, nor a proof that none exists")
        return f"{where} is reachable within the joint limits"


def classify(scenario: Scenario, center, radius: float, label: str = "disk", *, seed=0,
             max_boxes: int = MAX_BOXES, deadline: float | None = None) -> Reach:
    """:class:`Reach` of one disk: a witness pose (cheap), else a short proof (decides what is
    clearly out of reach), else a polished witness and the full proof; past ``deadline`` (a
    ``time.perf_counter()`` value) only the cheap steps, then "unknown"."""
    import time
    center = tuple(float(v) for v in center)

    def found(phi):
        return Reach(label, center, radius, "reachable", None if phi is None else tuple(map(float, phi)))
    phi = witness(scenario, center, radius, seed=seed, polish=False)
    if phi is not None:
        return found(phi)
    for boxes, polish in ((min(max_boxes, 5_000), True), (max_boxes, False)):
        if not polish and deadline is not None and time.perf_counter() > deadline:
            break
        # the short proof always runs (it is what `armnav run` checks); the rest within the deadline
        proof = prove_unreachable(scenario, center, radius, max_boxes=boxes, deadline=None if polish else deadline)
        if proof is True:
            return Reach(label, center, radius, "unreachable")
        if proof is False:   # a box's middle pose reached it
            return found(witness(scenario, center, radius, seed=seed + 1, starts=4 * WITNESS_STARTS))
        if polish and not (deadline is not None and time.perf_counter() > deadline):
            phi = witness(scenario, center, radius, seed=seed + 1, starts=4 * WITNESS_STARTS)
            if phi is not None:
                return found(phi)
    return Reach(label, center, radius, "unknown")


def scenario_reach(scenario: Scenario, *, max_boxes: int = MAX_BOXES, deadline: float | None = None) -> list[Reach]:
    """:class:`Reach` of every landmark (in order) and of the target (see :func:`classify`
    for ``deadline``)."""
    require_revolute(scenario, "the reachability proof")
    return [classify(scenario, d.center, d.radius, label, max_boxes=max_boxes, deadline=deadline)
            for label, d in scenario._disks()]


def require_reachable(scenario: Scenario, *, max_boxes: int = 5_000) -> None:
    """Raise ScenarioError naming the first landmark (or the target) that no pose in D reaches,
    where a short proof decides it; cheap (a witness pose per disk, usually well under 1 ms).
    What a short proof cannot decide is left to the run."""
    if scenario.arm.prismatic:   # no proof for prismatic chains yet: the run decides
        return
    from .errors import ScenarioError
    for label, d in scenario._disks():
        if witness(scenario, d.center, d.radius, polish=False) is not None:
            continue
        if prove_unreachable(scenario, d.center, d.radius, max_boxes=max_boxes) is True:
            raise ScenarioError(Reach(label, tuple(d.center), d.radius, "unreachable").sentence())
