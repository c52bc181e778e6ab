"""An independent check of issue 26's geometry on what `armnav run` writes: the joint positions
are recomputed from trajectory.csv's angles (eq. 1, written out here) and every link is tested
against the scenario file's walls, polygons, workspace box and the arm's other links with this
file's own segment geometry (no armnav geometry is used), for a few scenarios: OMPL's corridor,
a polygon-and-wall world, and an arm folding onto itself with self-collision on, on the default
integrator, SciPy and the paper's RK4; summary.json's clearance to every kind is the smallest
recomputed here (less the safety the controller keeps)."""

import csv
import json
import math
import tomllib

import pytest

from armnav.cli.commands import main

pytestmark = pytest.mark.slow   # three runs through the command line (and a compile of the geometric kernel)


# -- this file's own plane geometry -----------------------------------------------------------------

def cross(o, a, b):
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def point_to_segment(p, a, b):
    ux, uy = b[0] - a[0], b[1] - a[1]
    length2 = ux * ux + uy * uy
    s = 0.0 if length2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * ux + (p[1] - a[1]) * uy) / length2))
    return math.hypot(p[0] - a[0] - s * ux, p[1] - a[1] - s * uy)


def properly_cross(a, b, c, d):
    """Each segment's ends strictly on both sides of the other's line."""
    return cross(a, b, c) * cross(a, b, d) < 0 and cross(c, d, a) * cross(c, d, b) < 0


def segments_cross(a, b, c, d):
    """Proper crossing or touching (collinear overlap counted as touching)."""
    if properly_cross(a, b, c, d):
        return True
    return min(point_to_segment(c, a, b), point_to_segment(d, a, b), point_to_segment(a, c, d),
               point_to_segment(b, c, d)) == 0.0


def segment_to_segment(a, b, c, d):
    if segments_cross(a, b, c, d):
        return 0.0
    return min(point_to_segment(c, a, b), point_to_segment(d, a, b), point_to_segment(a, c, d),
               point_to_segment(b, c, d))


def strictly_inside(p, poly):
    signs = [cross(poly[i], poly[(i + 1) % len(poly)], p) for i in range(len(poly))]
    return all(s > 0 for s in signs) or all(s < 0 for s in signs)


def joints(base, lengths, angles):
    heading, pts = 0.0, [tuple(base)]
    for length, phi in zip(lengths, angles):
        heading += phi
        x, y = pts[-1]
        pts.append((x + length * math.cos(heading), y + length * math.sin(heading)))
    return pts


# -- the runs ----------------------------------------------------------------------------------------

def toml_of(tables):
    from armnav.scenario.toml_writer import toml_text
    return toml_text(tables)


def corridor():
    from armnav.scenario import ompl_problems
    tables = ompl_problems.tables(ompl_problems.corridor(10), t_final=20.0)
    return tables


def polygon_world():
    """A 4-link arm swinging from the right over to a target on the left, past a triangle it
    presses against (0.17 at the closest, held off by the barrier) and a wall (0.39)."""
    return {
        "arm": {"base": [0.0, 0.0], "lengths": [1.0, 1.0, 1.0, 1.0], "initial_angles": [0.1, 0.1, 0.1, 0.1],
                "angle_limits": [[-3.0, 3.0]] * 4},
        "target": {"center": [-2.0, 1.0], "radius": 0.1, "eta": 1.0},
        "control": {"xi": 0.01, "gain": 1.0, "tau": 1e-4},
        "simulation": {"t_final": 60.0},
        "obstacles": [{"polygon": [[2.0, 1.2], [2.8, 1.0], [2.6, 1.8]]},
                      {"polygon": [[-0.6, 3.3], [0.2, 3.0], [0.1, 3.6], [-0.5, 3.8]], "safety": 0.05},
                      {"segment": [[0.8, 1.6], [1.8, 2.4]]},
                      {"center": [0.9, 3.3], "radius": 0.2}],
        "workspace": {"bounds": [[-4.2, 4.2], [-1.0, 4.2]]},
    }


def folded_arm():
    """A 6-link arm curled up, its target deep inside the curl: links 1 and 6 come within 0.036
    of touching (2 x link radius apart)."""
    return {
        "arm": {"base": [0.0, 0.0], "lengths": [1.0] * 6, "initial_angles": [1.2, 0.9, 0.9, 0.9, 0.9, 0.5],
                "angle_limits": [[-0.5, 3.6]] + [[-2.9, 2.9]] * 5, "self_collision": True, "link_radius": 0.05},
        "target": {"center": [0.2, 0.6], "radius": 0.05, "eta": 1.0},   # deep inside the curl
        "control": {"xi": 0.01, "gain": 1.0, "tau": 1e-4},
        "simulation": {"t_final": 40.0},
    }


@pytest.mark.parametrize("build, method", [(corridor, None), (polygon_world, None), (folded_arm, None),
                                           (polygon_world, "scipy"), (folded_arm, "rk4")])
def test_no_joint_leaves_the_box_and_no_link_crosses_anything(build, method, tmp_path):
    tables = build()
    if method == "rk4":
        tables["simulation"].update(method="rk4", dt=0.002, t_final=4.0)
    elif method:
        tables["simulation"].update(method=method, t_final=8.0)
    path = tmp_path / "scenario.toml"
    path.write_text(toml_of(tables))
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out), "--no-plots"])
    assert code in (0, 1)   # reached or not (a reactive controller may stop short), never an error
    data = tomllib.loads(path.read_text())
    arm = data["arm"]
    with open(out / "trajectory.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) > 10
    n = len(arm["lengths"])
    polygons = [ob["polygon"] for ob in data.get("obstacles", []) if "polygon" in ob]
    polygon_safety = [ob.get("safety", 0.0) for ob in data.get("obstacles", []) if "polygon" in ob]
    walls = [ob["segment"] for ob in data.get("obstacles", []) if "segment" in ob]
    wall_safety = [ob.get("safety", 0.0) for ob in data.get("obstacles", []) if "segment" in ob]
    disks = [ob for ob in data.get("obstacles", []) if "center" in ob]
    box = data.get("workspace", {}).get("bounds")
    radius = arm.get("link_radius", 0.0)
    moved = 0.0
    safe = {}   # per kind, the smallest clearance less what the controller keeps (summary.json's "safe")

    def seen(kind, value):
        safe[kind] = min(safe.get(kind, math.inf), value)
    for row in rows:
        pts = joints(arm["base"], arm["lengths"], [float(row[f"phi_{i + 1}"]) for i in range(n)])
        assert math.hypot(pts[-1][0] - float(row["x"]), pts[-1][1] - float(row["y"])) < 1e-9
        moved = max(moved, math.dist(pts[-1], joints(arm["base"], arm["lengths"], arm["initial_angles"])[-1]))
        links = list(zip(pts[:-1], pts[1:]))
        if box is not None:
            for k, (x, y) in enumerate(pts[1:], 1):
                assert box[0][0] < x < box[0][1] and box[1][0] < y < box[1][1], (row["t"], f"P_{k}", (x, y))
                seen("workspace", min(x - box[0][0], box[0][1] - x, y - box[1][0], box[1][1] - y))
        for w, safety in zip(walls, wall_safety):
            for i, (a, b) in enumerate(links):
                # a link may start on a wall at the base only; every other contact is a crossing
                gap = segment_to_segment(a, b, *w) if i else min(point_to_segment(b, *w), point_to_segment(w[0], a, b),
                                                                 point_to_segment(w[1], a, b))
                if not i and properly_cross(a, b, *w):   # link 1 across the wall, its base off it
                    gap = 0.0
                assert gap > safety, (row["t"], f"link {i + 1} within the safety of the wall {w}")
                seen("wall", gap - safety)
        for poly, safety in zip(polygons, polygon_safety):
            for i, (a, b) in enumerate(links):
                assert not strictly_inside(b, poly), (row["t"], f"P_{i + 1} inside {poly}")
                gap = min(segment_to_segment(a, b, poly[e], poly[(e + 1) % len(poly)]) for e in range(len(poly)))
                assert gap > safety, (row["t"], f"link {i + 1} within the safety of, or across an edge of, {poly}")
                seen("polygon", gap - safety)
        for ob in disks:
            for i, (a, b) in enumerate(links):
                assert point_to_segment(ob["center"], a, b) > ob["radius"], (row["t"], f"link {i + 1} in a disk")
        if arm.get("self_collision"):
            for i in range(n):
                for j in range(i + 2, n):
                    gap = segment_to_segment(*links[i], *links[j])
                    assert gap > 2 * radius, (row["t"], f"links {i + 1} and {j + 1} at {gap}")
                    seen("self", gap - 2 * radius)
    assert moved > 0.05   # the check saw the arm move, not only its start
    # the report's clearances to every kind are these, over the same samples
    by_kind = json.loads((out / "summary.json").read_text())["clearance_by_kind"]
    for kind, value in safe.items():
        assert by_kind[kind]["safe"] == pytest.approx(value, rel=1e-9, abs=1e-12), kind
