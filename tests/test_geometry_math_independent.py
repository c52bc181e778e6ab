"""armnav's L_p and controller in worlds of issue 26 against MATH.md's text written out again
(tests/mathref_geometry.py, no armnav code): random convex polygons, walls, disks, a workspace
box, 3-8 link arms (some with prismatic joints, most with angle_limits), self-collision on or
off, a link radius, every mode. The value of eq. (8') and the velocity q' = -g dL/dq (its
gradient by the complex step) agree within 1e-9 relative. Measured over 80 worlds and 714
poses x modes (seed 1 of the same generator): within 1.0e-13 (L) and 1.5e-13 (q')."""

import warnings

import numpy as np

import mathref_geometry as ref

import armnav
from armnav.core import lyapunov as ly
from armnav.run.model import Model


def _convex(rng, center, size, k):
    while True:
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        if np.min(np.diff(np.r_[ang, ang[0] + 2 * np.pi])) > 0.4:
            break
    v = np.c_[np.cos(ang), np.sin(ang)] * size * rng.uniform(0.6, 1.4, (1, 2)) + center
    return v if rng.random() < 0.5 else v[::-1]   # either orientation


def _clear(pts, world):
    """Inside the domain by this file's own geometry: no joint inside or link across a shape,
    every W > 0, every joint inside the box, no non-neighbouring links crossing or touching."""
    n = len(pts) - 1
    links = [(pts[i], pts[i + 1]) for i in range(n)]
    for verts, safety, _ in world["polygons"] + world["walls"]:
        m = len(verts)
        edges = [(verts[j], verts[(j + 1) % m]) for j in range(m if m > 2 else 1)]
        for k in range(1, n + 1):
            if m > 2 and ref.inside_convex(pts[k], verts):
                return False
            d2 = ref.d2_point_polygon(pts[k], verts) if m > 2 else ref.d2_point_segment(pts[k], *verts)
            if d2 <= safety ** 2 + 1e-12:
                return False
        if any(ref.d2_point_segment(v, a, b) <= safety ** 2 + 1e-12 for v in verts for a, b in links):
            return False
        if any(ref.segments_cross(a, b, c, d) for a, b in links for c, d in edges):
            return False
    if world["bounds"] is not None:
        (x0, x1), (y0, y1) = world["bounds"]
        if not all(x0 < x < x1 and y0 < y < y1 for x, y in pts[1:]):
            return False
    if any(ref.d2_point_segment(np.array(c), a, b) <= r * r for c, r, _ in world["disks"] for a, b in links):
        return False
    if world["self_collision"]:
        r2 = (2 * world["link_radius"]) ** 2
        for i in range(n):
            for j in range(i + 2, n):
                if ref.segments_cross(*links[i], *links[j]) or min(
                        ref.d2_point_segment(links[i][0], *links[j]), ref.d2_point_segment(links[i][1], *links[j]),
                        ref.d2_point_segment(links[j][0], *links[i]), ref.d2_point_segment(links[j][1], *links[i])) <= r2:
                    return False
    return True


def _world(rng):
    n = int(rng.integers(3, 9))
    types = ["revolute"] + ["prismatic" if rng.random() < 0.15 else "revolute" for _ in range(n - 1)]
    lengths, fixed = rng.uniform(0.3, 1.0, n), rng.uniform(-1.0, 1.0, n)
    pri = [i for i, t in enumerate(types) if t == "prismatic"]
    llim = [(lengths[i] * rng.uniform(0.4, 0.8), lengths[i] * rng.uniform(1.2, 1.6)) for i in pri]
    rev = [i for i, t in enumerate(types) if t == "revolute"]
    ranges = [(-rng.uniform(1.0, 3.1), rng.uniform(1.0, 3.1)) for _ in rev] if rng.random() < 0.8 else None
    longest = lengths.copy()
    longest[pri] = [hi for _, hi in llim]
    reach, scale = float(np.sum(longest)), float(np.sum(longest)) / 2
    world = dict(
        polygons=[(_convex(rng, rng.uniform(-reach, reach, 2), rng.uniform(0.1, 0.5) * scale, int(rng.integers(3, 7))),
                   float(rng.choice([0.0, 0.05 * scale])), float(rng.uniform(0.005, 0.05))) for _ in range(int(rng.integers(0, 4)))],
        walls=[(np.array([c, c + rng.uniform(-1, 1, 2) * scale]), float(rng.choice([0.0, 0.03 * scale])),
                float(rng.uniform(0.005, 0.05))) for c in rng.uniform(-reach, reach, (int(rng.integers(0, 4)), 2))],
        disks=[(rng.uniform(-reach, reach, 2), float(rng.uniform(0.05, 0.2) * scale), 0.01) for _ in range(int(rng.integers(0, 2)))],
        bounds=[[-reach * rng.uniform(0.5, 1.1), reach * rng.uniform(0.5, 1.1)],
                [-reach * rng.uniform(0.5, 1.1), reach * rng.uniform(0.5, 1.1)]] if rng.random() < 0.6 else None,
        bounds_beta=float(rng.uniform(0.005, 0.05)), self_collision=rng.random() < 0.6, self_beta=0.01,
        rho=float(np.mean(longest)),   # MATH.md section 12: one mean link length (a prismatic link's longest)
        self_rho=float(np.mean(longest)))   # the self pairs': one too
    world["link_radius"] = float(rng.choice([0.0, 0.02 * scale])) if world["self_collision"] else 0.0
    arm = dict(base=np.zeros(2), types=types, lengths=lengths, fixed=fixed, angle_limits=ranges, length_limits=llim,
               theta=0.2, joint_max=2.8)
    return arm, world


def _pose(rng, arm):
    q = np.empty(len(arm["types"]))
    rev = [i for i, t in enumerate(arm["types"]) if t == "revolute"]
    limits = arm["angle_limits"] or [(arm["theta"], np.pi - arm["theta"])] + [(-arm["joint_max"], arm["joint_max"])] * (len(rev) - 1)
    for (lo, hi), i in zip(limits, rev):
        q[i] = rng.uniform(lo + 0.02, hi - 0.02)
    for (lo, hi), i in zip(arm["length_limits"], [i for i, t in enumerate(arm["types"]) if t != "revolute"]):
        q[i] = rng.uniform(lo + 0.01 * (hi - lo), hi - 0.01 * (hi - lo))
    return q


def _tables(arm, world, q0, target, landmark):
    types = arm["types"]
    a = {"base": [0.0, 0.0], "lengths": [float(q0[i] if t == "prismatic" else arm["lengths"][i]) for i, t in enumerate(types)],
         "initial_angles": [float(arm["fixed"][i] if t == "prismatic" else q0[i]) for i, t in enumerate(types)]}
    if "prismatic" in types:
        a.update(joint_types=list(types), length_limits=[list(map(float, x)) for x in arm["length_limits"]])
    if arm["angle_limits"] is not None:
        a["angle_limits"] = [list(map(float, x)) for x in arm["angle_limits"]]
    else:
        a.update(link1_limit=arm["theta"], joint_max=arm["joint_max"])
    if world["self_collision"]:
        a.update(self_collision=True, link_radius=world["link_radius"])
    obs = [{"polygon": v.tolist(), "safety": s, "beta": b} for v, s, b in world["polygons"]]
    obs += [{"segment": v.tolist(), "safety": s, "beta": b} for v, s, b in world["walls"]]
    obs += [{"center": c.tolist(), "radius": r, "beta": b} for c, r, b in world["disks"]]
    tables = {"arm": a, "target": {"center": target.tolist(), "radius": 0.05, "eta": 0.7},
              "control": {"xi": 0.03, "gain": 1.3, "tau": 2e-4}, "simulation": {"t_final": 1.0}}
    if landmark is not None:
        tables["landmarks"] = [{"center": landmark.tolist(), "radius": 0.1, "eta": 0.4}]
    if obs:
        tables["obstacles"] = obs
    if world["bounds"] is not None:
        tables["workspace"] = {"bounds": world["bounds"], "beta": world["bounds_beta"]}
    return tables


def compare(seed, worlds, poses):
    """The largest relative differences (L, q') over ``worlds`` random worlds, ``poses`` poses each."""
    rng = np.random.default_rng(seed)
    worst_l = worst_v = 0.0
    done = 0
    while done < worlds:
        arm, world = _world(rng)
        found = []
        for _ in range(4000):
            q = _pose(rng, arm)
            if _clear(ref.joint_points(arm["base"], arm["types"], arm["fixed"], arm["lengths"], q), world):
                found.append(q)
                if len(found) == poses + 2:
                    break
        if len(found) < poses + 2:
            continue
        # the target and the landmark: the end effectors of two poses in the domain
        x_t, x_l = (ref.joint_points(arm["base"], arm["types"], arm["fixed"], arm["lengths"], q)[-1] for q in found[-2:])
        landmark = x_l if rng.random() < 0.5 else None
        with warnings.catch_warnings():   # a landmark may break Def. 3's ordering (rule reach)
            warnings.simplefilter("ignore")
            model = Model.from_scenario(armnav.from_dict(_tables(arm, world, found[0], x_t, landmark)))
        done += 1
        for q in found[:poses]:
            for p in range(1, model.h + 2):
                center, eta = (x_l, 0.4) if landmark is not None and p == 1 else (x_t, 0.7)
                def value(z):
                    return ref.lyapunov(z, arm, world, {"xi": 0.03, "tau": 2e-4}, center, eta, x_t, 0.05)
                mine, theirs = float(value(q)), ly.lyapunov(model, p, q)
                worst_l = max(worst_l, abs(mine - theirs) / abs(mine))
                v = -1.3 * ref.gradient(value, q)
                worst_v = max(worst_v, float(np.linalg.norm(v - ly.joint_velocity(model, p, q)) / np.linalg.norm(v)))
    return worst_l, worst_v


def test_lyapunov_and_controller_agree_with_math_md_in_random_worlds():
    worst_l, worst_v = compare(seed=2, worlds=6, poses=2)
    assert worst_l < 1e-9 and worst_v < 1e-9, (worst_l, worst_v)
