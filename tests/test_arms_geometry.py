"""Several arms among polygons, walls and a workspace box, with self-collision (issues 25 and 26,
MATH.md section 12 "Several arms in the same world"): the composite's L with every arm's
geometric terms, its gradient and Hessian against central differences, its difference from the
disk-only composite being the arms' one-arm geometric terms summed (one set of term modules for
every K), compiled against SciPy, and an independent check of trajectory.csv: no joint leaves
the box, no link crosses a polygon edge, a wall or another arm's link.

The runs and the composite's geometric functions compile (``terms.composite_geometry`` and its
kernel): slow, as the one-arm geometric tests are. The disk-only composite is untouched
(``test_disk_only_arms_keep_their_composite``, quick)."""

from __future__ import annotations

import csv
import math
import tomllib

import numpy as np
import pytest

import armnav
from armnav.run.arms_model import ArmsModel
from armnav.scenario.arms import parse_arms, two_arm_example
from armnav.terms import GEOMETRY_TERMS, TERMS
from test_geometry_independent import joints as _joints, segment_to_segment as _segment_to_segment, strictly_inside

ARM = {"lengths": [1.0, 1.0, 1.0], "link1_limit": 0.2, "joint_max": 2.8, "link_radius": 0.1, "gain": 1.0}


def close_world(geometry=True):
    """Two arms near every kind at their start: arm 1's link 2 0.27 from a triangle's vertex and
    its end 0.19 below the box's top; arm 2 (4 links, a prismatic joint, self-collision) with its
    joint 3 0.35 from a wall and its links 1 and 4 folded within the self pairs' range."""
    d = {"arms": [
        {**ARM, "base": [0.0, 0.0], "initial_angles": [0.5, 0.6, 0.6],
         "target": {"center": [2.5, 1.4], "radius": 0.25, "eta": 0.1}},
        {**ARM, "base": [3.5, 0.0], "initial_angles": [2.2, 1.2, 1.2, 1.3], "lengths": [1.0, 1.0, 1.0, 1.0],
         "joint_types": ["revolute", "prismatic", "revolute", "revolute"], "length_limits": [[0.5, 1.6]],
         "self_collision": geometry, "link_radius": 0.05,
         "target": {"center": [0.9, 0.5], "radius": 0.25, "eta": 0.1}}],
        "control": {"xi": 0.01, "tau": 1e-4, "arm_beta": 0.01, "attractor": "landmark"},
        "simulation": {"t_final": 60.0}}
    if geometry:
        d["obstacles"] = [{"polygon": [[1.55, 1.2], [2.0, 1.0], [1.9, 1.5]], "beta": 0.01},
                          {"segment": [[1.4, -0.9], [1.5, -0.3]], "beta": 0.01}]
        d["workspace"] = {"bounds": [[-0.5, 4.2], [-1.2, 2.55]], "beta": 0.01}
    return parse_arms(d)


def world_tables(t_final=80.0, geometry=True):
    """The two-arm example (arms 1 and 2 cross over) with a triangle in arm 1's way, a wall in
    arm 2's and a box: without the geometric terms arm 1's end effector goes through the triangle
    (21 samples of 640) and arm 2's through the wall (5); with them both reach, 0.28 and 0.086 clear."""
    data = two_arm_example(t_final=t_final).to_dict()
    if geometry:
        data["obstacles"] = [{"polygon": [[2.3, 1.75], [2.8, 1.6], [2.7, 2.1]]},
                             {"segment": [[1.3, 0.0], [1.3, 0.4]]}]
        data["workspace"] = {"bounds": [[-0.5, 4.0], [-0.8, 2.6]]}
        for arm in data["arms"]:
            arm["self_collision"] = True
    return data


def test_disk_only_arms_keep_their_composite():
    """No geometry: the disk-only composite and its kernel, nothing new compiled; any geometric
    kind (here one arm's self-collision) puts every arm on the geometric term set."""
    from armnav.integrators import _rodas_composite
    from armnav.terms import composite
    model = ArmsModel.from_scenario(two_arm_example())
    assert model.math is composite and model.kernel is _rodas_composite
    assert all(m.terms == TERMS for m in model.models)
    data = two_arm_example().to_dict()
    data["arms"][1]["self_collision"] = True
    model = ArmsModel.from_scenario(parse_arms(data))
    assert model.math.__name__ == "armnav.terms.composite_geometry"
    assert model.kernel.__name__ == "armnav.integrators._rodas_composite_geometry"
    assert all(m.terms == GEOMETRY_TERMS for m in model.models)


def _states(model, count, rng, spread=0.03):
    out = []
    while len(out) < count:
        q = model.phi0 + spread * rng.standard_normal(model.n)
        modes = tuple(int(rng.integers(1, m.h + 2)) for m in model.models)
        if model.math.value_at(0.0, q, *model.args(modes))[1] > 1e-3:
            out.append((q, modes))
    return out


@pytest.mark.slow
def test_gradient_and_hessian_match_central_differences():
    model = ArmsModel.from_scenario(close_world())
    G = model.math
    eps = 1e-6
    for q, modes in _states(model, 5, np.random.default_rng(5)):
        args = model.args(modes)
        value = lambda x: G.value_at(0.0, x, *args)[0]   # noqa: E731
        grad = lambda x: G.gradient_at(0.0, x, *args)     # noqa: E731
        e = np.eye(q.size)
        g, h = grad(q), G.hessian_at(0.0, q, *args)
        g_fd = np.array([(value(q + eps * d) - value(q - eps * d)) / (2 * eps) for d in e])
        h_fd = np.array([(grad(q + eps * d) - grad(q - eps * d)) / (2 * eps) for d in e])
        assert np.max(np.abs(g - g_fd)) <= 1e-6 * np.max(np.abs(g)) + 1e-9
        assert np.max(np.abs(h - h_fd)) <= 1e-5 * np.max(np.abs(h)) + 1e-8
        assert np.allclose(h, h.T, rtol=1e-12, atol=1e-12 * np.max(np.abs(h)))


@pytest.mark.slow
def test_the_composite_adds_each_arms_one_arm_geometric_terms():
    """L, dL/dq and the Hessian of the composite in the world, less the disk-only composite's at
    the same state, are the sum over the arms of their one-arm models' (geometry less none):
    the composite reuses the one-arm term functions, and each is large here."""
    geo, plain = ArmsModel.from_scenario(close_world()), ArmsModel.from_scenario(close_world(False))
    assert plain.math.__name__ == "armnav.terms.composite"
    for q, modes in _states(geo, 4, np.random.default_rng(8)):
        ga, pa = geo.args(modes), plain.args(modes)
        dl = geo.math.value_at(0.0, q, *ga)[0] - plain.math.value_at(0.0, q, *pa)[0]
        dg = geo.math.gradient_at(0.0, q, *ga) - plain.math.gradient_at(0.0, q, *pa)
        dh = geo.math.hessian_at(0.0, q, *ga) - plain.math.hessian_at(0.0, q, *pa)
        want_l, want_g, want_h = 0.0, np.zeros(q.size), np.zeros((q.size, q.size))
        o = geo.offsets
        for a, (mg, mp, qa, p) in enumerate(zip(geo.bare, plain.bare, geo.split(q), modes)):
            one = []
            for m in (mg, mp):
                from armnav.terms.compose import mode_params
                tp, toff = m.term_params
                args = (mode_params(m, p), m.fixed, m.jt, tp.copy(), toff)
                one.append((m.math.value_at(0.0, qa, *args)[0], m.math.gradient_at(0.0, qa, *args),
                            m.math.hessian_at(0.0, qa, *args)))
            want_l += one[0][0] - one[1][0]
            want_g[o[a]:o[a + 1]] = one[0][1] - one[1][1]
            want_h[o[a]:o[a + 1], o[a]:o[a + 1]] = one[0][2] - one[1][2]
            assert np.max(np.abs(want_g[o[a]:o[a + 1]])) > 0.1   # each arm's geometry pushes it
        assert dl == pytest.approx(want_l, rel=1e-10)
        assert np.max(np.abs(dg - want_g)) <= 1e-10 * np.max(np.abs(want_g))
        assert np.max(np.abs(dh - want_h)) <= 1e-10 * np.max(np.abs(want_h))


@pytest.mark.slow
def test_compiled_and_scipy_agree_in_the_world():
    sc = parse_arms(world_tables())
    a = armnav.simulate(sc, method="compiled")
    b = armnav.simulate(sc, method="scipy")
    assert a.status == b.status == "reached"
    t = np.array([5.0, 20.0, 40.0, 60.0, 75.0])
    assert np.max(np.abs(a.at(t) - b.at(t))) < 1e-5
    for ra, rb in zip(a.arms, b.arms):
        assert len(ra.switch_times) == len(rb.switch_times)   # arm 1 passes its landmark (an event)
        assert np.allclose(ra.switch_times, rb.switch_times, atol=1e-5)
    # each arm's record: the clearance to every kind, the closest pair named (as one arm's)
    one, two = a.arms
    assert set(one.clearance_by_kind) == set(two.clearance_by_kind) == {"polygon", "wall", "workspace", "self"}
    assert 0.2 < one.clearance_by_kind["polygon"]["clearance"] < 0.4   # it passes under the triangle
    assert 0.0 < two.clearance_by_kind["wall"]["clearance"] < 0.2      # over the wall's top
    assert two.clearance_closest["kind"] == "wall" and one.clearance_kept and two.clearance_kept
    for r in a.arms:   # what each arm's floor certifies, every kind, below what it measured
        assert r.clearance_bounds and all(0 < b["bound"] <= b["measured"] for b in r.clearance_bounds)


# -- an independent check of trajectory.csv (the plane geometry of test_geometry_independent, no armnav) --

def _violations(data, rows):
    """Every sample's contacts: a joint outside the box, a link touching or crossing a polygon
    edge or a wall, links of two arms closer than r_a + r_b, an arm's non-neighbouring links
    closer than 2 r (with self-collision)."""
    obstacles = data.get("obstacles", [])
    polygons = [ob["polygon"] for ob in obstacles if "polygon" in ob]
    walls = [ob["segment"] for ob in obstacles if "segment" in ob]
    box = data.get("workspace", {}).get("bounds")
    bad = []
    for row in rows:
        links = []
        for a, arm in enumerate(data["arms"]):
            n = len(arm["lengths"])
            pts = _joints(arm["base"], arm["lengths"], [float(row[f"arm{a + 1}_phi_{i + 1}"]) for i in range(n)])
            assert math.hypot(pts[-1][0] - float(row[f"arm{a + 1}_x"]), pts[-1][1] - float(row[f"arm{a + 1}_y"])) < 1e-9
            own = list(zip(pts[:-1], pts[1:]))
            links.append(own)
            if box is not None and not all(box[0][0] < x < box[0][1] and box[1][0] < y < box[1][1] for x, y in pts[1:]):
                bad.append((row["t"], f"arm {a + 1} leaves the box"))
            for i, (p, q) in enumerate(own):
                for w in walls:
                    if _segment_to_segment(p, q, *w) == 0.0:
                        bad.append((row["t"], f"arm {a + 1}'s link {i + 1} on the wall {w}"))
                for poly in polygons:
                    if strictly_inside(q, poly):
                        bad.append((row["t"], f"arm {a + 1}'s joint {i + 1} inside {poly}"))
                    edges = zip(poly, poly[1:] + poly[:1])
                    if min(_segment_to_segment(p, q, c, d) for c, d in edges) == 0:
                        bad.append((row["t"], f"arm {a + 1}'s link {i + 1} across an edge of {poly}"))
            if arm.get("self_collision"):
                r = arm.get("link_radius", 0.0)
                for i in range(n):
                    for j in range(i + 2, n):
                        if not _segment_to_segment(*own[i], *own[j]) > 2 * r:
                            bad.append((row["t"], f"arm {a + 1}'s links {i + 1} and {j + 1}"))
        for a in range(len(links)):
            for b in range(a + 1, len(links)):
                r = data["arms"][a].get("link_radius", 0.0) + data["arms"][b].get("link_radius", 0.0)
                gap = min(_segment_to_segment(*la, *lb) for la in links[a] for lb in links[b])
                if not gap > r:
                    bad.append((row["t"], f"arms {a + 1} and {b + 1} at {gap}"))
    return bad


@pytest.mark.slow
@pytest.mark.parametrize("geometry", [True, False])
def test_no_link_crosses_a_polygon_a_wall_or_another_arm(geometry, tmp_path):
    """``armnav run`` on the world; trajectory.csv's angles are turned into links here and
    checked against the file's own polygon, wall and box. The same arms without the geometric
    terms (geometry=False: the world is only checked, not in the file) must go through it, or
    the check would not see a crossing."""
    from armnav.cli.commands import main
    from armnav.scenario.toml_writer import toml_text
    world = world_tables()
    data = world if geometry else world_tables(geometry=False)
    path = tmp_path / "scenario.toml"
    path.write_text(toml_text(data))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-plots"]) == 0   # reached
    data = tomllib.loads(path.read_text())
    with open(out / "trajectory.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) > 100
    checked = {**data, **{k: world[k] for k in ("obstacles", "workspace")}}
    bad = _violations(checked, rows)
    if geometry:
        assert bad == []
    else:
        assert any("across an edge" in b for _, b in bad) and any("on the wall" in b for _, b in bad)
