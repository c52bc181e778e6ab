"""Issue 26's static shapes in the robot exports and the MuJoCo loop: polygons (a box when a
rectangle, else a convex mesh prism in MJCF, its edges as thin boxes in URDF), walls (capsules
in MJCF, thin boxes in URDF), links as capsules of ``link_radius``; the loop's clearance from
the shapes and MuJoCo's contacts with them."""

import csv
import json
import math
import tomllib
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import armnav
from armnav.cli import commands as cli
from armnav.core.clearance import shape_clearances
from armnav.physics.mjcf import mjcf
from armnav.present.export import urdf
from armnav.scenario.schema import state_box

from test_physics import SHORT

RECT = [[1.0, -0.1], [1.1, -0.1], [1.1, 0.0], [1.0, 0.0]]
TRIANGLE = [[0.2, 0.5], [0.4, 0.45], [0.3, 0.7]]
WALL = [[1.5, -0.6], [1.7, 0.3]]


def scenario(link_radius=0.05, t_final=3.0, shapes=True, only_box=False):
    t = tomllib.loads(SHORT)
    t["arm"]["link_radius"] = link_radius
    t["simulation"]["t_final"] = t_final
    if shapes:
        t["obstacles"] = [{"polygon": RECT, "beta": 1e-4}] + ([] if only_box else [{"polygon": TRIANGLE},
                                                                                   {"segment": WALL}])
    return armnav.from_dict(t)


def test_urdf_writes_polygons_walls_and_capsule_links():
    sc = scenario()
    root = ET.fromstring(urdf(sc))
    links = {e.get("name"): e for e in root.findall("link")}
    fixed = {j.find("child").get("link"): j for j in root.findall("joint") if j.get("type") == "fixed"}
    for name in ("polygon_1", "polygon_2", "wall_1"):
        assert fixed[name].find("parent").get("link") == "world"
    # the rectangle: one box, its sides and centre
    (box,) = links["polygon_1"].findall("collision")
    assert [float(v) for v in box.find("geometry/box").get("size").split()[:2]] == pytest.approx([0.1, 0.1])
    assert [float(v) for v in box.find("origin").get("xyz").split()[:2]] == pytest.approx([1.05, -0.05])
    # the triangle: its three edges, each a box from vertex to vertex
    edges = links["polygon_2"].findall("collision")
    assert len(edges) == 3
    v = np.array(TRIANGLE)
    for e, (c, d) in zip(edges, zip(v, np.roll(v, -1, axis=0))):
        length = float(e.find("geometry/box").get("size").split()[0])
        centre = [float(x) for x in e.find("origin").get("xyz").split()[:2]]
        yaw = float(e.find("origin").get("rpy").split()[2])
        assert length == pytest.approx(np.hypot(*(d - c)))
        assert centre == pytest.approx((c + d) / 2)
        assert [math.cos(yaw), math.sin(yaw)] == pytest.approx((d - c) / length)
    (wall,) = links["wall_1"].findall("collision")
    assert float(wall.find("geometry/box").get("size").split()[0]) == pytest.approx(np.hypot(0.2, 0.9))
    # each link: a capsule of link_radius (a cylinder and two spheres, URDF has no capsule)
    for i, length in enumerate(sc.arm.lengths, start=1):
        col = links[f"link_{i}"].findall("collision")
        assert float(col[0].find("geometry/cylinder").get("radius")) == 0.05
        assert float(col[0].find("geometry/cylinder").get("length")) == pytest.approx(length)
        assert [float(c.find("geometry/sphere").get("radius")) for c in col[1:]] == [0.05, 0.05]
    # without link_radius or shapes: the paper's file, unchanged
    assert "polygon" not in urdf(scenario(0.0, shapes=False)) and "<sphere" not in urdf(scenario(0.0, shapes=False))


def test_mjcf_shapes_collide_with_the_links_capsules_as_the_geometry_says():
    """At random poses MuJoCo finds a contact of a link's capsule with a shape exactly where the
    link's distance to it (recomputed here) is below link_radius; links never meet each other."""
    mujoco = pytest.importorskip("mujoco")
    r = 0.05
    sc = scenario(r)
    model = mujoco.MjModel.from_xml_string(mjcf(sc))
    kinds = {model.geom(g).name: int(model.geom_type[g]) for g in range(model.ngeom)}
    assert kinds["polygon_1"] == mujoco.mjtGeom.mjGEOM_BOX and kinds["polygon_2"] == mujoco.mjtGeom.mjGEOM_MESH
    assert kinds["wall_1"] == mujoco.mjtGeom.mjGEOM_CAPSULE
    data = mujoco.MjData(model)
    shapes = {"polygon_1": RECT, "polygon_2": TRIANGLE, "wall_1": WALL}
    rng = np.random.default_rng(11)
    box = state_box(sc.arm)
    agree = touching = 0
    for _ in range(400):
        q = np.array([rng.uniform(lo, hi) for lo, hi in box])
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        pts = sc.arm.chain.positions(q)
        found = set()
        for c in data.contact[:data.ncon]:
            names = sorted((model.geom(int(g)).name for g in (c.geom1, c.geom2)), key=lambda x: x in shapes)
            assert names[0].endswith("_collision") and names[1] in shapes, names   # never link-link
            found.add((names[1], int(names[0].split("_")[1])))
        for name, v in shapes.items():
            d = shape_clearances(pts, v)   # (n,) each link's distance to the shape
            for link, di in enumerate(d, start=1):
                if abs(di - r) < 1e-6:
                    continue
                assert ((name, link) in found) == (di < r), (name, link, di)
                agree += 1
                touching += di < r
    assert agree > 3000 and touching > 20   # both cases were seen
    # no shapes: no collision geoms at all (the exports of the paper's example are unchanged)
    assert "_collision" not in mjcf(scenario(r, shapes=False))


@pytest.mark.slow
def test_physics_reports_contact_with_a_polygon_and_clearance_from_the_shapes(tmp_path, capsys):
    """A link radius the barrier does not keep (it keeps d > safety = 0): the capsule of link 2
    meets the box, MuJoCo reports the contact and the geometric clearance agrees with its depth;
    a thin arm keeps clear, its clearance the one recomputed from trajectory.csv."""
    pytest.importorskip("mujoco")
    from armnav.physics.loop import run_physics
    fat = run_physics(scenario(0.2, only_box=True))
    f = fat.facts
    assert not f["shapes_kept"] and f["min_shape_clearance"] < 0 and fat.status != "reached"
    assert f["shape_clearance_at"]["link"] == 2 and f["shape_clearance_at"]["shape"] == "obstacles[0]"
    assert f["contacts"]["physics_steps"] > 0 and f["contacts"]["first"]["geoms"] == ["link_2", "polygon_1"]
    assert f["contacts"]["max_depth"] == pytest.approx(-f["min_shape_clearance"], rel=0.2)
    assert "in contact" in fat.message and "MuJoCo contact: link_2 and polygon_1" in fat.report()
    # the thin arm, through the command line
    path = tmp_path / "thin.toml"
    path.write_text(scenario(0.005).to_toml())
    out = tmp_path / "out"
    assert cli.main(["physics", str(path), "--out", str(out), "--no-progress", "--no-plots"]) in (0, 1)
    s = json.loads((out / "summary.json").read_text())
    assert s["shapes_kept"] and s["contacts"]["physics_steps"] == 0 and s["contacts"]["first"] is None
    rows = list(csv.DictReader((out / "trajectory.csv").open()))
    q = np.array([[float(r[f"phi_{i}"]) for i in (1, 2, 3)] for r in rows])
    sc = scenario(0.005)
    pts = sc.arm.chain.positions(q)
    again = min(float(np.min(shape_clearances(pts, v))) for v in (RECT, TRIANGLE, WALL)) - 0.005
    assert again >= s["min_shape_clearance"] - 1e-12 and again == pytest.approx(s["min_shape_clearance"], abs=2e-3)
    assert "shapes:        min clearance" in capsys.readouterr().out


@pytest.mark.slow
def test_physics_reports_the_workspace_box_and_the_arms_own_links(tmp_path, capsys):
    """OMPL's corridor (examples/corridor.toml, self_collision and a workspace box) on the rigid
    body, with a speed limit: every joint's margin inside the box and the smallest distance of two
    links that are not neighbours, as recomputed from trajectory.csv."""
    pytest.importorskip("mujoco")
    from pathlib import Path
    from armnav.core.clearance import box_clearances, self_distances
    src = Path(__file__).resolve().parents[1] / "examples" / "corridor.toml"
    path = tmp_path / "corridor.toml"
    path.write_text(src.read_text().replace("tau = 0.0001", "tau = 0.0001\nmax_joint_speed = 1.0"))
    out = tmp_path / "out"
    assert cli.main(["physics", str(path), "--t-final", "1", "--out", str(out), "--no-progress", "--no-plots"]) in (0, 1)
    s = json.loads((out / "summary.json").read_text())
    assert s["workspace_kept"] and s["self_kept"] and s["shapes_kept"] and s["contacts"]["physics_steps"] == 0
    sc = armnav.load_scenario(path)
    rows = list(csv.DictReader((out / "trajectory.csv").open()))
    q = np.array([[float(r[f"phi_{i}"]) for i in range(1, 11)] for r in rows])
    pts = sc.arm.chain.positions(q)
    box = float(np.min(box_clearances(pts, sc.workspace.bounds)))
    own = min(float(np.min(self_distances(p))) for p in pts) - 2 * sc.arm.link_radius
    assert box >= s["min_workspace_margin"] - 1e-12 and box == pytest.approx(s["min_workspace_margin"], abs=1e-3)
    assert own >= s["min_self_clearance"] - 1e-12 and own == pytest.approx(s["min_self_clearance"], abs=1e-3)
    report = capsys.readouterr().out
    assert "workspace box: min margin" in report and "own links:     min clearance" in report
