"""What the arm can reach within its joint limits (MATH.md section 3: theta < phi_1 < pi - theta,
|phi_i| < phimax_i; section 10: l_min_i < l_i < l_max_i for a prismatic joint, whose relative
angle is fixed), not only within the annulus of its lengths.

A disk is *reachable* when some pose in D puts the end effector inside it. Two one-sided tools:

- :func:`witness` looks for such a pose by bounded least squares on eq. (1) from a few
  starts (exact Jacobian, eq. 2); a pose found proves the disk reachable.
- :func:`prove_unreachable` is a branch and bound over boxes of joint states (angles, and the
  lengths of prismatic joints): over a box the end effector lies in a region bounded from the
  tip inwards by annular sectors (:func:`_bound_gap`), so a box whose region misses the target
  disk is discarded. When every box is discarded, no pose in the closure of D reaches the
  disk: a proof. A prismatic link's length interval only widens the sectors (a conservative
  bound that tightens as the boxes split), so the proof stays one-sided: it never calls a
  reachable disk unreachable, and what it cannot decide within its caps is "unknown".

:func:`classify` combines them: ``"reachable"``, ``"unreachable"`` (proven) or ``"unknown"``
(neither within the work caps), so a caller can refuse what is decidable before any run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..scenario.schema import Scenario, state_box, state_scale
from ..core.switching import disk_gap

MAX_BOXES = 50_000       # boxes examined by one proof before it gives up ("unknown"; ~1 s)
WITNESS_STARTS = 12      # least-squares starts before the proof is tried


def joint_box(scenario: Scenario) -> np.ndarray:
    """(n, 2) closed ranges of the joint states: angles, and a prismatic joint's length limits
    (:func:`armnav.scenario.schema.state_box` of its arm)."""
    return state_box(scenario.arm)


def _inside(box: np.ndarray, inset: float) -> np.ndarray:
    """The box shrunk by ``inset`` (but never past its middle)."""
    mid = box.mean(axis=1)
    half = np.maximum((box[:, 1] - box[:, 0]) / 2 - inset, 0.0)
    return np.stack([mid - half, mid + half], axis=1)


def _projected_lm(chain, c, starts, lo, hi, iterations=60, goal=0.0):
    """Damped least squares on eq. (1) from many starts at once, each step clipped to the box,
    until one start is within ``goal`` of c. starts (k, n) -> poses (k, n), distances |X - c| (k,)."""
    phi = np.clip(starts, lo, hi)
    for _ in range(iterations):
        pts = chain.positions(phi)                              # (k, n+1, 2)
        e = pts[:, -1] - c                                      # (k, 2)
        if np.any(np.hypot(e[:, 0], e[:, 1]) < goal):
            break
        jac = chain.columns(pts, phi)                           # (k, n, 2): eq. (2), or u_i (section 10)
        m = np.einsum("kni,knj->kij", jac, jac)
        m += (1e-3 * np.trace(m, axis1=1, axis2=2) + 1e-12)[:, None, None] * np.eye(2)
        y = np.linalg.solve(m, e[..., None])[..., 0]
        phi = np.clip(phi - np.einsum("kni,ki->kn", jac, y), lo, hi)
    x = chain.positions(phi)[:, -1]
    return phi, np.hypot(*(x - c).T)


def witness(scenario: Scenario, center, radius: float, *, starts=WITNESS_STARTS, seed=0,
            inset: float = 1e-3, extra_starts=(), polish: bool = True) -> np.ndarray | None:
    """A pose q (n,) strictly inside D, each state at least ``inset`` from its limits, whose end
    effector lies within half the radius of the disk's centre (well inside, so that a
    controller's path can enter it), or None if the starts found none.

    The starts: the given ``extra_starts``, the scenario's initial pose, the middle of the
    box, then seeded uniform poses; all at once by damped least squares clipped to the box,
    then, if none got there and ``polish``, SciPy's bounded least squares from the same starts.
    """
    arm = scenario.arm
    chain = arm.chain
    c = np.asarray(center, float)
    box = _inside(joint_box(scenario), inset)
    lo, hi = box[:, 0], box[:, 1]
    if np.any(hi <= lo):
        return None
    rng = np.random.default_rng(seed)
    guesses = [np.asarray(g, float) for g in extra_starts]
    guesses += [np.array(arm.initial_state, float), box.mean(axis=1)]
    guesses += [rng.uniform(lo, hi) for _ in range(max(0, starts - len(guesses)))]
    goal = 0.5 * radius
    phi, dist = _projected_lm(chain, c, np.array(guesses), lo, hi, goal=goal)
    if np.any(dist < goal):
        return phi[int(np.argmax(dist < goal))]
    if not polish:
        return None
    from scipy.optimize import least_squares

    def residual(q):
        return chain.positions(q)[-1] - c

    def jac(q):
        return chain.columns(chain.positions(q), q).T           # (2, n)

    for g in guesses:
        sol = least_squares(residual, np.clip(g, lo, hi), jac=jac, bounds=(lo, hi), xtol=1e-12, ftol=1e-12,
                            gtol=1e-12, max_nfev=200)
        q = np.clip(sol.x, lo, hi)
        if np.hypot(*residual(q)) < goal:
            return q
    return None


def comfortable_poses(scenario: Scenario, center, radius: float, *, count: int = 3, starts: int = 24,
                      seed=0, inset: float = 1e-3) -> list[np.ndarray]:
    """Up to ``count`` distinct poses in D (each state ``inset`` inside its limits) that put the end
    effector within half the radius of the disk's centre, farthest from the joint limits first
    (largest smallest distance of a state to its limit). Angles and lengths are compared on one
    scale (:func:`armnav.scenario.schema.state_scale`: a prismatic joint's stroke counts as pi), for
    the distance to the limits and for "distinct" (0.3 rad apart, or 0.3 / pi of a stroke)."""
    box = _inside(joint_box(scenario), inset)
    lo, hi = box[:, 0], box[:, 1]
    if np.any(hi <= lo):
        return []
    rng = np.random.default_rng(seed)
    guesses = np.vstack([box.mean(axis=1), rng.uniform(lo, hi, (starts - 1, len(lo)))])
    phi, dist = _projected_lm(scenario.arm.chain, np.asarray(center, float), guesses, lo, hi, iterations=80)
    ok = phi[dist < 0.5 * radius]
    unit = state_scale(joint_box(scenario), scenario.arm.chain.prismatic)
    margin = np.min(np.minimum(ok - lo, hi - ok) / unit, axis=1)
    out: list[np.ndarray] = []
    for i in np.argsort(-margin):
        if not any(np.max(np.abs(ok[i] - q) / unit) < 0.3 for q in out):
            out.append(ok[i])
        if len(out) == count:
            break
    return out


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


def _links(boxes, chain):
    """Each link's relative-angle and length intervals over boxes of joint states (k, n, 2):
    a revolute joint's angle is its box, its length fixed; a prismatic joint's length is its
    box, its angle fixed (MATH.md section 10). -> angles (k, n, 2), lengths (k, n, 2)."""
    fixed = np.broadcast_to(chain.fixed[None, :, None], boxes.shape)
    if chain.all_revolute:
        return boxes, fixed
    pr = chain.prismatic[None, :, None]
    return np.where(pr, fixed, boxes), np.where(pr, boxes, fixed)


def _dilated(r0, r1, a0, a1, delta):
    """Polar bounds of a sector's points moved by at most ``delta`` (k,): the radii widen by delta,
    the angles by asin(delta / r0) (every angle once delta reaches r0). delta = 0: unchanged."""
    moved = delta > 0
    span_ok = (a1 - a0 < 2 * math.pi) & (delta < r0)
    turn = np.arcsin(np.clip(delta / np.where(r0 > 0, r0, 1.0), 0.0, 1.0))
    b0 = np.where(moved, np.where(span_ok, a0 - turn, 0.0), a0)
    b1 = np.where(moved, np.where(span_ok, a1 + turn, FULL), a1)
    return np.where(moved, np.maximum(r0 - delta, 0.0), r0), r1 + delta, b0, b1


def _bound_gap(boxes, chain, q):
    """Lower bound on |X - base - q| over each box of joint states (k, n, 2) -> (k,).

    From the tip inwards: the sub-arm of links i..n, seen from joint i in the frame of link
    i-1, lies in an annular sector (radii and angles); adding link i and turning joint i over
    its interval gives the sector of links i-1..n. A prismatic link i of length in [L0, L1]
    adds l e_x = L e_x + (l - L) e_x, L the middle: the sector shifted by L, then dilated by
    (L1 - L0) / 2 (:func:`_dilated`); its joint turns by its fixed angle. For the first joint,
    exactly: X - base = Rot(phi_1) (l_1 e_x + W_2), so the distance from q is that of
    Rot(-phi_1) q - l_1 e_x to the sector W_2, over phi_1's interval: sampled, minus |q|
    times half the spacing (the distance is |q|-Lipschitz in phi_1), minus half of l_1's
    interval (it is 1-Lipschitz in l_1).
    """
    k, n = boxes.shape[0], boxes.shape[1]
    angles, lengths = _links(boxes, chain)
    if n == 1:
        r0 = r1 = np.zeros(k)
        a0, a1 = np.zeros(k), np.full(k, FULL)
    else:
        r0, r1 = lengths[:, -1, 0].copy(), lengths[:, -1, 1].copy()
        a0, a1 = angles[:, -1, 0].copy(), angles[:, -1, 1].copy()
    for i in range(n - 2, 0, -1):
        mid, half = lengths[:, i].mean(axis=1), (lengths[:, i, 1] - lengths[:, i, 0]) / 2
        r0, r1, b0, b1 = _dilated(*_shifted(mid, r0, r1, a0, a1), half)
        full = b1 - b0 >= 2 * math.pi
        a0 = np.where(full, 0.0, b0 + angles[:, i, 0])
        a1 = np.where(full, FULL, b1 + angles[:, i, 1])
    m = ARC_SAMPLES
    s = np.linspace(0.0, 1.0, m)
    phi1 = angles[:, 0, 0, None] + s * (angles[:, 0, 1] - angles[:, 0, 0])[:, None]       # (k, m)
    c, sn = np.cos(phi1), np.sin(phi1)
    l1 = lengths[:, 0].mean(axis=1)[:, None]
    w = np.stack([c * q[0] + sn * q[1] - l1, -sn * q[0] + c * q[1]], axis=-1)  # (k, m, 2)
    rep = [np.repeat(v, m) for v in (r0, r1, a0, a1)]
    dist = _sector_distance(w.reshape(-1, 2), *rep).reshape(k, m).min(axis=1)
    slack = float(np.hypot(*q)) * (angles[:, 0, 1] - angles[:, 0, 0]) / (2 * (m - 1))
    slack = slack + (lengths[:, 0, 1] - lengths[:, 0, 0]) / 2
    return np.maximum(dist - slack, 0.0)


def prove_unreachable(scenario: Scenario, center, radius: float, *, max_boxes: int = MAX_BOXES,
                      deadline: float | None = None) -> bool | None:
    """True if no pose in the closure of D puts the end effector inside the disk (proven);
    False if a pose is found that does; None if ``max_boxes`` boxes, or the time up to
    ``deadline`` (a ``time.perf_counter()`` value), did not decide it (always, for a joint type
    other than the built-in ones: the sectors below bound revolute and prismatic links only)."""
    import time
    from ..core.chain import BUILTIN_NAMES
    arm = scenario.arm
    if any(t not in BUILTIN_NAMES for t in arm.types):
        return None
    chain = arm.chain
    c = np.asarray(center, float)
    q = c - chain.base
    longest = np.array(arm.max_lengths(), float)
    # how far a unit of a box's width moves X: a turn of joint i by sum_{j >= i} l_j, a length by 1
    weight = np.where(chain.prismatic, 1.0, np.cumsum(longest[::-1])[::-1])
    boxes = joint_box(scenario)[None]               # (k, n, 2)
    seen = 0
    while boxes.shape[0]:
        seen += boxes.shape[0]
        if seen > max_boxes or (deadline is not None and time.perf_counter() > deadline):
            return None
        boxes = boxes[_bound_gap(boxes, chain, q) < radius]
        if not boxes.shape[0]:
            return True
        mids = boxes.mean(axis=2)
        x_mid = chain.positions(mids)[:, -1]
        if np.any(disk_gap(x_mid.T, c, radius) < 0):
            return False
        width = boxes[..., 1] - boxes[..., 0]
        split = np.argmax(width * weight, axis=1)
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
    prismatic: bool = False                  # the arm has prismatic joints (their limits are named)

    def sentence(self) -> str:
        where = f"`{self.label}` (centre {list(self.center)!r}, radius {self.radius:g})"
        if self.verdict == "unreachable":
            lengths = " and l_min_i <= l_i <= l_max_i (prismatic joints)" if self.prismatic else ""
            return (f"{where} cannot be reached within the joint limits: no pose with theta < phi_1 < "
                    f"pi - theta and |phi_i| <= phimax_i{lengths} puts the end effector in its disk")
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
    pr = bool(scenario.arm.prismatic)

    def found(phi):
        return Reach(label, center, radius, "reachable", None if phi is None else tuple(map(float, phi)), pr)
    phi = witness(scenario, center, radius, seed=seed, polish=False)
    if phi is not None:
        return found(phi)
    for boxes, polish in ((min(max_boxes, 5_000), True), (max_boxes, False)):
        if not polish and deadline is not None and time.perf_counter() > deadline:
            break
        # the short proof always runs (it is what `armnav run` checks); the rest within the deadline
        proof = prove_unreachable(scenario, center, radius, max_boxes=boxes, deadline=None if polish else deadline)
        if proof is True:
            return Reach(label, center, radius, "unreachable", prismatic=pr)
        if proof is False:   # a box's middle pose reached it
            return found(witness(scenario, center, radius, seed=seed + 1, starts=4 * WITNESS_STARTS))
        if polish and not (deadline is not None and time.perf_counter() > deadline):
            phi = witness(scenario, center, radius, seed=seed + 1, starts=4 * WITNESS_STARTS)
            if phi is not None:
                return found(phi)
    return Reach(label, center, radius, "unknown", prismatic=pr)


def scenario_reach(scenario: Scenario, *, max_boxes: int = MAX_BOXES, deadline: float | None = None) -> list[Reach]:
    """:class:`Reach` of every landmark (in order) and of the target (see :func:`classify`
    for ``deadline``)."""
    return [classify(scenario, d.center, d.radius, label, max_boxes=max_boxes, deadline=deadline)
            for label, d in scenario._disks()]


def require_reachable(scenario: Scenario, *, max_boxes: int = 5_000) -> None:
    """Raise ScenarioError naming the first landmark (or the target) that no pose in D reaches,
    where a short proof decides it; cheap (a witness pose per disk, usually well under 1 ms).
    What a short proof cannot decide is left to the run."""
    from ..support.errors import ScenarioError
    for label, d in scenario._disks():
        if witness(scenario, d.center, d.radius, polish=False) is not None:
            continue
        if prove_unreachable(scenario, d.center, d.radius, max_boxes=max_boxes) is True:
            raise ScenarioError(Reach(label, tuple(d.center), d.radius, "unreachable",
                                      prismatic=bool(scenario.arm.prismatic)).sentence())
