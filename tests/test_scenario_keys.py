"""Issue 26's scenario keys (/work/SPEC26.md, MATH.md section 12): `[arm] angle_limits`,
`self_collision`, `link_radius`; `[workspace] bounds`; `[[obstacles]] polygon` / `segment`.
Each loads into its dataclass, round-trips through to_dict / to_toml, reaches the model's terms
only when given, and each bad value is refused in one line naming the field and the value."""

import copy
import math
import tomllib

import numpy as np
import pytest

import armnav
from armnav.cli.commands import main
from armnav.scenario import ompl_problems


def corridor_tables(**arm) -> dict:
    """OMPL's corridor (n = 10) as scenario tables: a straight chain along the floor of a box
    with two blocks above it."""
    pb = ompl_problems.corridor(10)
    return {
        "arm": {"base": pb.base.tolist(), "lengths": pb.lengths.tolist(), "initial_angles": pb.start.tolist(),
                "angle_limits": pb.angle_limits.tolist(), "self_collision": True, **arm},
        "target": {"center": [0.8, 0.1], "radius": 0.02, "eta": 1.0},
        "control": {"xi": 0.01, "gain": 1.0, "tau": 1e-4},
        "simulation": {"t_final": 5.0},
        "obstacles": [{"polygon": p.tolist()} for p in pb.polygons],
        "workspace": {"bounds": pb.bounds.tolist()},
    }


def refused(tables) -> str:
    with pytest.raises(armnav.ScenarioError) as e:
        armnav.from_dict(tables)
    message = str(e.value)
    assert "\n" not in message
    return message


def changed(change) -> dict:
    tables = copy.deepcopy(corridor_tables())
    change(tables)
    return tables


# -- [arm] angle_limits -------------------------------------------------------------------------

def test_angle_limits_load_and_replace_the_papers_limits():
    sc = armnav.from_dict(corridor_tables())
    assert sc.arm.angle_limits == ((-math.pi, math.pi),) * 10
    assert sc.arm.link1_limit is None and sc.arm.joint_max is None
    from armnav.scenario.schema import joint_box, state_box
    assert joint_box(sc.arm).tolist() == [[-math.pi, math.pi]] * 10 == state_box(sc.arm).tolist()
    from armnav.terms.joint_limits import count, margin_names
    assert count(sc.arm) == 20   # both sides of every range
    assert margin_names(sc.arm)[:2] == ["S_1 = phi_1 - min_1", "S_2 = max_1 - phi_1"]


def test_angle_limits_are_the_barrier_of_both_sides():
    """T = sum tau / (phi - min) + tau / (max - phi) at the start, through the model's packed terms."""
    tables = corridor_tables()
    tables["arm"]["angle_limits"] = [[-1.0 - 0.1 * i, 2.0 + 0.05 * i] for i in range(10)]
    sc = armnav.from_dict(tables)
    model = armnav.Model.from_scenario(sc)
    assert model.angle_limits.shape == (10, 2)
    from armnav.terms import joint_limits
    tp, toff = model.term_params
    q = np.array(sc.arm.initial_angles)
    value, margin = joint_limits.value_grad(0.0, q, np.zeros(11), np.zeros(11), tp, int(toff[0]), np.zeros(10),
                                            np.zeros(0), np.zeros((2, 11)))
    lo, hi = np.array(tables["arm"]["angle_limits"]).T
    assert value == pytest.approx(np.sum(1e-4 / (q - lo) + 1e-4 / (hi - q)), rel=1e-12)
    assert margin == pytest.approx(np.min(np.r_[q - lo, hi - q]))


def test_angle_limits_in_degrees():
    tables = corridor_tables()
    tables["arm"]["angle_unit"] = "deg"
    tables["arm"]["angle_limits"] = [[-180.0, 180.0]] * 10
    tables["arm"]["initial_angles"] = [1e-5] * 10
    assert armnav.from_dict(tables).arm.angle_limits[0] == pytest.approx((-math.pi, math.pi))


@pytest.mark.parametrize("change, field, words", [
    (lambda t: t["arm"].update(angle_limits=[[-3, 3]] * 3), "arm.angle_limits", "one [min, max] per revolute joint (10)"),
    (lambda t: t["arm"].update(angle_limits=[[1, 0]] + [[-3, 3]] * 9), "arm.angle_limits[0]", "min < max"),
    (lambda t: t["arm"].update(angle_limits=[[2, 2]] + [[-3, 3]] * 9), "arm.angle_limits[0]", "min < max"),
    (lambda t: t["arm"].update(angle_limits=[[-7, 1]] + [[-3, 3]] * 9), "arm.angle_limits[0]", "[-2pi, 2pi]"),
    (lambda t: t["arm"].update(angle_limits=[[0.1, 1]] + [[-3, 3]] * 9), "arm.initial_angles[0]", "outside D"),
    (lambda t: t["arm"].update(link1_limit=0.3), "arm.angle_limits", "replaces `arm.link1_limit`"),
    (lambda t: t["arm"].update(joint_max=2.0), "arm.angle_limits", "replaces `arm.joint_max`"),
    (lambda t: t["arm"].pop("angle_limits"), "arm.link1_limit", "missing key"),
])
def test_bad_angle_limits_are_refused_in_one_line(change, field, words):
    message = refused(changed(change))
    assert f"`{field}`" in message and words in message


# -- [arm] self_collision, link_radius ----------------------------------------------------------

def test_self_collision_and_link_radius_load_with_defaults():
    sc = armnav.from_dict(corridor_tables(link_radius=0.01))
    assert sc.arm.self_collision is True and sc.arm.link_radius == 0.01
    paper = armnav.paper_example()
    assert paper.arm.self_collision is False and paper.arm.link_radius == 0.0
    assert "self_collision" not in paper.to_toml() and "link_radius" not in paper.to_toml()


@pytest.mark.parametrize("change, field, words", [
    (lambda t: t["arm"].update(initial_angles=[0.1, 3.0, 3.0, 3.0] + [0.0] * 6), "arm.initial_angles",
     "links 1 and 3 are 0 apart"),
    (lambda t: t["arm"].update(initial_angles=[1e-7] * 9 + [3.1], link_radius=0.01), "arm.initial_angles",
     "links 8 and 10"),
    (lambda t: t["arm"].update(link_radius=-1.0), "arm.link_radius", ">= 0"),
    (lambda t: t["arm"].update(self_collision=1), "arm.self_collision", "true or false"),
])
def test_bad_self_collision_is_refused_in_one_line(change, field, words):
    message = refused(changed(change))
    assert f"`{field}`" in message and words in message


def test_a_folded_start_is_allowed_without_self_collision():
    tables = changed(lambda t: t["arm"].update(initial_angles=[0.1, 3.0, 3.0, 3.0] + [0.0] * 6,
                                               self_collision=False))
    tables.pop("workspace")
    tables["obstacles"] = []
    assert armnav.from_dict(tables).arm.self_collision is False


# -- [workspace] --------------------------------------------------------------------------------

def test_workspace_loads_and_the_base_may_sit_on_its_edge():
    sc = armnav.from_dict(corridor_tables())
    assert sc.workspace == armnav.Workspace(bounds=((0.0, 1.25), (0.0, 1.25)))
    assert sc.arm.base[0] == 0.0 and sc.workspace.beta == 0.01


@pytest.mark.parametrize("change, field, words", [
    (lambda t: t.update(workspace={"bounds": [[1.0, 0.5], [0, 1.25]]}), "workspace.bounds[0]", "min < max"),
    (lambda t: t.update(workspace={"bounds": [[0, 1.25]]}), "workspace.bounds", "[[xmin, xmax], [ymin, ymax]]"),
    (lambda t: t.update(workspace={"bounds": [[-0.1, 0.5], [0, 1.25]]}), "workspace.bounds",
     "the end effector (P_10) starts at"),
    (lambda t: t.update(workspace={"bounds": [[0.1, 1.25], [0, 1.25]]}), "workspace.bounds", "leaves out the arm's base"),
    (lambda t: t.update(workspace={"bounds": [[-0.1, 1.25], [0, 0.184301]]}), "workspace.bounds", "not strictly inside"),
    (lambda t: t["target"].update(center=[-0.1, 0.3]), "workspace.bounds", "leaves out the centre of `target`"),
    (lambda t: t.update(workspace={"bounds": [[0, 1.25], [0, 1.25]], "beta": 0}), "workspace.beta", "> 0"),
    (lambda t: t.update(workspace={"bound": [[0, 1.25], [0, 1.25]]}), "workspace.bound", "unknown key"),
])
def test_bad_workspace_is_refused_in_one_line(change, field, words):
    message = refused(changed(change))
    assert f"`{field}`" in message and words in message


# -- [[obstacles]] polygon, segment ---------------------------------------------------------------

def test_polygons_and_walls_load_by_kind_keeping_their_file_index():
    tables = corridor_tables()
    clockwise = [[1.1, 0.5], [1.1, 0.6], [1.2, 0.6], [1.2, 0.5]]
    tables["obstacles"] = ([{"segment": [[1.0, 0.05], [1.1, 0.15]], "beta": 0.2, "safety": 0.01},
                            {"center": [0.5, 0.7], "radius": 0.05}, {"polygon": clockwise, "safety": 0.02}]
                           + tables["obstacles"])
    sc = armnav.from_dict(tables)
    assert [ob.name for ob in sc.obstacles] == ["obstacles[1]"]
    assert [p.name for p in sc.polygons] == ["obstacles[2]", "obstacles[3]", "obstacles[4]"]
    assert sc.polygons[0].vertices == tuple(map(tuple, clockwise))   # stored as given (either orientation)
    assert sc.polygons[0].safety == 0.02 and sc.polygons[1].beta == 0.01
    assert sc.walls == (armnav.Wall(segment=((1.0, 0.05), (1.1, 0.15)), beta=0.2, safety=0.01),)
    assert sc.walls[0].name == "obstacles[0]"


def test_a_base_on_a_wall_is_allowed():
    tables = corridor_tables()
    tables["obstacles"].append({"segment": [[0.0, 0.0], [0.0, 0.3]]})   # through the base, on the box's edge
    assert len(armnav.from_dict(tables).walls) == 1


PENTAGRAM = [[math.cos(a) * 0.05 + 1.0, math.sin(a) * 0.05 + 0.5] for a in np.arange(5) * 4 * math.pi / 5]


@pytest.mark.parametrize("obstacle, field, words", [
    ({"polygon": [[1.0, 0.5], [1.2, 0.5], [1.05, 0.55], [1.0, 0.7]]}, "obstacles[2].polygon", "must be convex"),
    ({"polygon": [[1.0, 0.5], [1.1, 0.5], [1.0, 0.6], [1.1, 0.6]]}, "obstacles[2].polygon", "must be convex"),
    ({"polygon": PENTAGRAM}, "obstacles[2].polygon", "crosses itself"),
    ({"polygon": [[1.0, 0.5], [1.1, 0.5], [1.2, 0.5]]}, "obstacles[2].polygon", "degenerate"),
    ({"polygon": [[1.0, 0.5], [1.1, 0.5], [1.1, 0.5], [1.0, 0.6]]}, "obstacles[2].polygon", "degenerate"),
    ({"polygon": [[1.0, 0.5], [1.1, 0.5]]}, "obstacles[2].polygon", "3 or more"),
    ({"polygon": [[1.0, 0.5], [1.1, "x"], [1.0, 0.6]]}, "obstacles[2].polygon[1][1]", "number"),
    ({"polygon": [[0.5, 0.0], [0.6, 0.0], [0.6, 0.5]]}, "obstacles[2].polygon", "touches link 6 of the arm"),
    ({"polygon": [[0.5, 0.19], [0.6, 0.19], [0.6, 0.3]], "safety": 0.01}, "obstacles[2].polygon",
     "not more than its safety 0.01"),
    ({"polygon": [[0.7, 0.05], [0.9, 0.05], [0.9, 0.15]]}, "obstacles[2].polygon", "covers the centre of `target`"),
    ({"segment": [[0.5, 0.5], [0.5, 0.5]]}, "obstacles[2].segment", "length 0"),
    ({"segment": [[0.5, 0.0], [0.5, 0.5]]}, "obstacles[2].segment", "touches link 6 of the arm"),
    ({"segment": [[0.5, 0.0], [0.5, 0.5], [0.6, 0.6]]}, "obstacles[2].segment", "2 [x, y] points"),
    ({"segment": [[1.0, 0.5], [1.1, 0.6]], "beta": -1.0}, "obstacles[2].beta", "> 0"),
    ({"polygon": [[1.0, 0.5], [1.1, 0.5], [1.0, 0.6]], "safety": -1.0}, "obstacles[2].safety", ">= 0"),
    ({"polygon": [[1.0, 0.5], [1.1, 0.5], [1.0, 0.6]], "center": [1, 1], "radius": 0.1}, "obstacles[2]",
     "one kind of obstacle"),
    ({"polygon": [[1.0, 0.5], [1.1, 0.5], [1.0, 0.6]], "segment": [[1, 1], [1, 2]]}, "obstacles[2]",
     "one kind of obstacle"),
    ({"beta": 0.1}, "obstacles[2]", "none of them"),
    ({"center": [1.0, 0.7]}, "obstacles[2].radius", "missing key"),
])
def test_bad_obstacles_are_refused_in_one_line(obstacle, field, words):
    message = refused(changed(lambda t: t["obstacles"].append(obstacle)))
    assert f"`{field}`" in message and words in message


def test_a_bad_polygon_file_exits_2_with_one_line(tmp_path, capsys):
    tables = changed(lambda t: t["obstacles"].append({"polygon": [[1.0, 0.5], [1.1, 0.5], [1.0, 0.6], [1.1, 0.6]]}))
    path = tmp_path / "bad.toml"
    from armnav.scenario.toml_writer import toml_text
    path.write_text(toml_text(tables))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "`obstacles[2].polygon` = [[1.0, 0.5], [1.1, 0.5]" in err
    assert not out.exists()


# -- round trips ----------------------------------------------------------------------------------

def test_to_dict_and_to_toml_round_trip_every_kind():
    tables = corridor_tables(link_radius=0.005)
    tables["obstacles"] = ([{"segment": [[1.0, 0.05], [1.1, 0.15]], "beta": 0.2}, {"center": [0.5, 0.7], "radius": 0.05}]
                           + tables["obstacles"])
    tables["workspace"]["beta"] = 0.05
    sc = armnav.from_dict(tables)
    again = armnav.from_dict(tomllib.loads(sc.to_toml()))
    assert again == sc and armnav.from_dict(sc.to_dict()) == sc
    kinds = [next(k for k in ("center", "polygon", "segment") if k in ob) for ob in sc.to_dict()["obstacles"]]
    assert kinds == ["center", "polygon", "polygon", "segment"]   # disks, then polygons, then segments
    assert sc.to_dict()["workspace"] == {"bounds": [[0.0, 1.25], [0.0, 1.25]], "beta": 0.05}
    assert again.arm.angle_limits == sc.arm.angle_limits and again.arm.link_radius == 0.005


def test_the_new_objects_are_exported_from_armnav():
    for name in ("Polygon", "Wall", "Workspace"):
        assert name in armnav.__all__ and getattr(armnav, name).__module__ == "armnav.scenario.schema"


# -- [[arms]] --------------------------------------------------------------------------------------

def test_arms_take_self_collision_and_link_radius_per_arm_and_share_the_world():
    from armnav.scenario.arms import parse_arms, two_arm_example
    data = two_arm_example().to_dict()
    data["arms"][0]["self_collision"] = True
    data["arms"][1]["link_radius"] = 0.05
    data["arms"][1]["angle_limits"] = [[0.1, 3.0], [-2.8, 2.8], [-2.8, 2.8]]
    for key in ("link1_limit", "joint_max"):
        data["arms"][1].pop(key)
    data["workspace"] = {"bounds": [[-2.0, 6.0], [-1.0, 4.0]]}
    data["obstacles"] = [{"segment": [[1.5, -1.0], [2.0, -0.5]]}, {"polygon": [[1.6, 3.0], [2.0, 3.0], [1.8, 3.3]]}]
    sc = parse_arms(data)
    assert sc.arms[0].arm.self_collision and not sc.arms[1].arm.self_collision
    assert sc.link_radii == (0.1, 0.05) == tuple(a.arm.link_radius for a in sc.arms)
    assert sc.arms[1].arm.angle_limits[0] == (0.1, 3.0)
    assert sc.workspace.bounds == ((-2.0, 6.0), (-1.0, 4.0)) and len(sc.walls) == 1 and len(sc.polygons) == 1
    assert all(a.walls == sc.walls and a.workspace == sc.workspace for a in sc.arms)
    assert parse_arms(sc.to_dict()).to_dict() == sc.to_dict()
    data["arms"][1]["link_radius"] = -1.0
    with pytest.raises(armnav.ScenarioError, match=r"`arms\[1\]\.link_radius` must be >= 0"):
        parse_arms(data)


def test_arms_link_radii_given_set_the_arms_own():
    from armnav.scenario.arms import ArmsScenario, two_arm_example
    sc = two_arm_example()
    other = ArmsScenario(arms=sc.arms, link_radii=(0.2, 0.0), arm_beta=sc.arm_beta)
    assert other.link_radii == (0.2, 0.0) and other.arms[0].arm.link_radius == 0.2


# -- the model -------------------------------------------------------------------------------------

def test_the_model_adds_the_geometric_terms_only_when_the_scenario_has_them():
    from armnav.terms import GEOMETRY_TERMS, TERMS
    paper = armnav.Model.from_scenario(armnav.paper_example())
    assert paper.terms is TERMS and paper.geometry is None and paper.angle_limits is None
    model = armnav.Model.from_scenario(armnav.from_dict(corridor_tables()))
    assert model.terms == GEOMETRY_TERMS
    active = {t.name for t in model.terms if t.active(model)}
    assert active == {"joint_limits", "polygons", "workspace", "self_collision"}
    tp, toff = model.term_params
    sizes = dict(zip((t.name for t in model.terms), np.diff(toff)))
    assert sizes["walls"] == 0 and sizes["polygons"] > 0 and sizes["workspace"] == 7
    assert not model.structured_ok
    # each kind alone activates its own term
    tables = corridor_tables(self_collision=False)
    tables.pop("workspace")
    tables["obstacles"] = [{"segment": [[1.0, 0.5], [1.1, 0.6]]}]
    model = armnav.Model.from_scenario(armnav.from_dict(tables))
    assert {t.name for t in model.terms if t.active(model)} == {"joint_limits", "walls"}
    tables["obstacles"] = []
    model = armnav.Model.from_scenario(armnav.from_dict(tables))
    assert model.terms is TERMS and model.geometry is None   # angle_limits alone: the joint-limit term's rows


def test_the_geometric_terms_see_the_scenarios_polygons():
    """The model's packed polygon term has the barrier of the file's polygon: its margin at the
    start is the smallest clearance W = d^2 / 2 of the joints and vertices (MATH.md section 12)."""
    tables = corridor_tables(self_collision=False)
    tables.pop("workspace")
    tables["obstacles"] = [{"polygon": [[0.3, 0.25], [0.5, 0.25], [0.4, 0.4]]}]
    sc = armnav.from_dict(tables)
    model = armnav.Model.from_scenario(sc)
    from armnav.terms import compose
    values, margins, _ = model.math.term_values_grads(0.0, model.phi0, compose.mode_params(model, 1), model.fixed,
                                                      model.jt, *model.term_params)
    k = [t.name for t in model.terms].index("polygons")
    pts = sc.arm.chain.positions(sc.arm.initial_state)
    gap = 0.25 - pts[5, 1]   # P_5 (x = 0.5) under the vertex (0.5, 0.25): the arm rises (angles 1e-7)
    assert margins[k] == pytest.approx(0.5 * gap ** 2, rel=1e-9)
    assert values[k] > 0


def test_several_arms_with_geometry_build_each_arms_geometric_terms():
    """[[arms]] with a wall and one arm's self_collision run (no refusal since issue 25's
    composite takes them): every arm's model has the shared wall, its own self_collision flag,
    and the geometric composite (tests/test_arms_geometry.py runs them)."""
    from armnav.run.arms_model import ArmsModel
    from armnav.scenario.arms import parse_arms, two_arm_example
    data = two_arm_example(t_final=1.0).to_dict()
    data["obstacles"] = [{"segment": [[1.5, -1.0], [2.0, -0.5]]}]
    data["arms"][1]["self_collision"] = True
    model = ArmsModel.from_scenario(parse_arms(data))
    assert [m.geometry.walls.tolist() for m in model.models] == [[[[1.5, -1.0], [2.0, -0.5]]]] * 2
    assert [m.geometry.self_collision for m in model.models] == [False, True]
    assert model.math.__name__ == "armnav.terms.composite_geometry"
