"""Issue 26's geometry through a run (MATH.md section 12): every integrator, rk4's per-step
certificate against jumping a link over a wall, a polygon edge or another link of the arm, the
clearance to every kind with the closest pair named (report, summary.json), `armnav run` on a
file with the keys (examples/corridor.toml) and `armnav sweep` through one."""

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import armnav
from armnav.cli.commands import main
from armnav.core.clearance import geometry_gaps, geometry_swept_slack, segment_distance
from armnav.core.closed_loop import ModeDynamics
from armnav.scenario import ompl_problems
from armnav.scenario.toml_writer import toml_text

ROOT = Path(__file__).resolve().parents[1]


def wall_world(**arm) -> dict:
    """A 3-link arm beside a thin wall, the target beyond it."""
    return {
        "arm": {"base": [0.0, 0.0], "lengths": [1.0, 1.0, 1.0], "initial_angles": [0.1, 0.2, 0.2],
                "angle_limits": [[-3.0, 3.0]] * 3, **arm},
        "target": {"center": [0.5, 2.5], "radius": 0.1, "eta": 1.0},
        "control": {"xi": 0.01, "gain": 1.0, "tau": 1e-4},
        "simulation": {"t_final": 5.0},
        "obstacles": [{"segment": [[1.5, 1.2], [2.8, 1.2]]},
                      {"polygon": [[-1.5, 1.0], [-0.8, 1.0], [-1.0, 1.6]]}],
        "workspace": {"bounds": [[-3.2, 3.2], [-1.0, 3.2]]},
    }


def dynamics(tables):
    sc = armnav.from_dict(tables)
    return sc, ModeDynamics(armnav.Model.from_scenario(sc), 1)


# -- the certificate of a straight move -------------------------------------------------------------

def test_geometry_swept_slack_is_a_sound_bound_of_a_straight_move():
    """Where the slack is > 0, no point of any link moving straight comes within the safety of a
    polygon or a wall, nor within 2 r of a link that is not its neighbour (brute force over the
    move); a link swept across a wall with both ends clear has slack <= 0."""
    from armnav.run.model import Geometry
    rng = np.random.default_rng(26)
    geometry = Geometry(polygons=(np.array([[0.0, 0.0], [0.6, 0.1], [0.3, 0.5]]),),
                        polygon_safety=np.array([0.05]), polygon_beta=np.array([0.01]),
                        walls=np.array([[[1.0, -1.0], [1.2, 0.8]]]), wall_safety=np.array([0.0]),
                        wall_beta=np.array([0.01]), self_collision=True, link_radius=0.02)
    checked = 0
    for _ in range(150):
        p0 = rng.uniform(-1.5, 2.0, (5, 2))
        p1 = p0 + rng.normal(0, 0.2, (5, 2))
        p1[0] = p0[0]   # the base does not move (the barriers leave it free to sit on a wall)
        slack = {(kind, k): v for kind, k, v in geometry_swept_slack(p0, p1, geometry)}
        for tau in np.linspace(0.0, 1.0, 41):
            p = p0 + tau * (p1 - p0)
            for kind, k, _, safe in geometry_gaps(p, geometry):
                ok = slack[(kind, k)] > 0 if kind != "workspace" else None
                if kind == "self":   # brute force: the links' distance
                    d = segment_distance(p[:-1, None], p[1:, None], p[None, :-1], p[None, 1:]) - 0.04
                    near = np.abs(np.subtract.outer(np.arange(4), np.arange(4))) >= 2
                    assert np.all(d[ok & near] > -1e-12)
                else:   # the barriers' own clearance at every pose of the move
                    assert not np.any(ok & (safe <= 0)), (kind, tau)
                checked += int(np.sum(ok)) if ok is not None else 0
    assert checked > 1000
    p0 = np.array([[0.0, 0.0], [1.0, -0.2]])   # one link swung up clean across a short wall: both ends clear
    p1 = np.array([[0.0, 0.0], [0.8, 0.8]])
    walls = Geometry(walls=np.array([[[0.6, 0.3], [0.6, 0.5]]]), wall_safety=np.array([0.0]), wall_beta=np.array([0.01]))
    assert all(s[0] > 0 for _, _, _, s in geometry_gaps(p0[None], walls)) and \
        all(s[0] > 0 for _, _, _, s in geometry_gaps(p1[None], walls))
    [(_, _, slack)] = geometry_swept_slack(p0, p1, walls)
    assert slack[0] <= 0


def test_a_step_that_swings_a_link_across_a_wall_is_named():
    """ModeDynamics.jumped (what rk4 checks every step with) names the wall a step with both
    ends clear swings link 3 across; outside() names what a pose breaks, for every kind."""
    sc, md = dynamics(wall_world())
    phi0 = np.array([0.1, 0.2, 0.2])
    pts0 = sc.arm.chain.positions(phi0)
    assert pts0[-1][1] < 1.2   # the end effector under the wall
    phi1 = np.array([0.1, 0.2, 2.1])   # link 3 swung up and round past the wall's left end, through it
    assert md.outside(phi0) is None and md.outside(phi1) is None
    bad = md.jumped(phi0, 0.0, phi1, 0.1)
    assert bad is not None and bad.what == "jump link 3 across obstacles[0] (wall)"
    assert md.jumped(phi0, 0.0, phi0 + 1e-4, 0.1) is None
    # each kind a pose breaks, named
    assert md.outside(np.array([0.1, 0.2, 1.0])).what == "hit obstacles[0] (wall) with link 3"
    assert md.outside(np.array([2.0, 0.3, 0.1])).what.startswith("hit obstacles[1] (polygon) with link")
    assert md.outside(np.array([-0.3, -0.5, 0.0])).what.startswith("leave the workspace box with the end of link")
    _, folded = dynamics(wall_world(self_collision=True))
    cross = folded.outside(np.array([0.2, 2.6, 2.6]))
    assert cross is not None and cross.what == "cross link 1 with link 3"


def test_rk4_refuses_a_step_too_coarse_for_the_corridor_naming_what_it_would_hit():
    tables = ompl_problems.tables(ompl_problems.corridor(10), gain=50.0, t_final=1.0)
    with pytest.raises(armnav.DomainError, match=r"rk4 with dt = 0\.05 would hit obstacles\[1\] \(polygon\) with link"):
        armnav.simulate(armnav.from_dict(tables), method="rk4", dt=0.05)


# -- every integrator -------------------------------------------------------------------------------

@pytest.mark.slow
def test_every_integrator_runs_the_corridor_alike_and_keeps_every_clearance():
    """compiled, scipy and rk4 (a fine dt) on OMPL's corridor for 2 time units: the same end point,
    every clearance kept, the closest pair named."""
    tables = ompl_problems.tables(ompl_problems.corridor(10), gain=50.0, t_final=2.0)
    sc = armnav.from_dict(tables)
    runs = {m: armnav.simulate(sc, method=m, **({"dt": 5e-4} if m == "rk4" else {}))
            for m in ("compiled", "scipy", "rk4")}
    for method, res in runs.items():
        assert res.method == method and res.clearance_kept and res.domain_kept, method
        # a fixed step on these stiff barriers lets L rise a little (rk4's own message says so)
        assert res.lyapunov_nonincreasing or method == "rk4", method
        assert res.clearance_closest["between"] == "the end of link 5 and the workspace box", method
        assert set(res.clearance_by_kind) == {"polygon", "workspace", "self"}
    x = {m: r.end_effector[-1] for m, r in runs.items()}
    assert np.allclose(x["compiled"], x["scipy"], atol=1e-5) and np.allclose(x["rk4"], x["scipy"], atol=1e-3)


@pytest.mark.slow
def test_the_report_and_summary_name_the_closest_pair(tmp_path):
    path = tmp_path / "walls.toml"
    path.write_text(toml_text(wall_world(self_collision=True)))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-plots", "--method", "scipy"]) in (0, 1)
    summary = json.loads((out / "summary.json").read_text())
    closest = summary["clearance_closest"]
    assert closest["kind"] in {"wall", "polygon", "workspace", "self"} and closest["between"]
    assert set(summary["clearance_by_kind"]) == {"wall", "polygon", "workspace", "self"}
    assert summary["clearance_by_kind"]["wall"]["between"].endswith("and obstacles[0] (wall)")
    assert summary["clearance_by_kind"]["polygon"]["between"].endswith("and obstacles[1] (polygon)")
    assert summary["min_clearance"] == pytest.approx(min(e["clearance"] for e in summary["clearance_by_kind"].values()))
    assert summary["clearance_kept"] is True
    [bound] = summary["clearance_bounds"]   # one mode: what the floor certifies, below what was measured
    assert 0 < bound["bound"] <= bound["measured"] == pytest.approx(closest["safe"])


def test_the_floors_certificate_for_the_geometric_barriers_is_sound():
    """geometry_floor_clearance: at the certified clearance each kind's pair barrier eps beta psi(W)
    is already >= L, so (psi decreasing) no smaller clearance is possible while L <= lmax."""
    from armnav.core.clearance import geometry_floor_clearance
    from armnav.run.model import Geometry

    def psi(w, wc):
        return (1 - w / wc) ** 3 / w if w < wc else 0.0
    rho, eps = 0.3, 1e-4
    for lmax in (1e-3, 1.0, 1e3):
        for kind, g, beta, r in [
                ("polygon", Geometry(polygons=(np.eye(3)[:, :2],), polygon_safety=np.array([0.05]),
                                     polygon_beta=np.array([0.02]), range=rho), 0.02, 0.05),
                ("wall", Geometry(walls=np.zeros((1, 2, 2)), wall_safety=np.array([0.0]), wall_beta=np.array([0.5]),
                                  range=rho), 0.5, 0.0),
                ("self", Geometry(self_collision=True, link_radius=0.01, self_beta=0.01, range=rho), 0.01, 0.02)]:
            c = geometry_floor_clearance(eps, g, lmax)
            w, wc = 0.5 * ((r + c) ** 2 - r * r), 0.5 * ((r + rho) ** 2 - r * r)
            assert c > 0 and (w >= 0.5 * wc * (1 - 1e-12) or eps * beta * psi(w, wc) >= lmax * (1 - 1e-9)), (kind, lmax)
        box = Geometry(bounds=np.array([[0.0, 1.0], [0.0, 1.0]]), bounds_beta=0.1, range=rho)
        c = geometry_floor_clearance(eps, box, lmax)
        assert c >= 0.5 * rho * (1 - 1e-12) or eps * 0.1 * psi(c, rho) >= lmax * (1 - 1e-9)


def test_a_disk_only_run_keeps_its_report_and_summary():
    """Without the new kinds nothing changes: no closest-pair entries, the disks' report line."""
    sc = armnav.load_scenario(ROOT / "examples" / "obstacle.toml")
    res = armnav.simulate(sc, t_final=0.3)
    assert res.clearance_closest is None and res.clearance_by_kind is None
    assert "from the nearest obstacle" in res.report()


# -- the command line -------------------------------------------------------------------------------

@pytest.mark.slow
def test_examples_corridor_runs_and_says_where_it_stops(tmp_path):
    out = tmp_path / "out"
    code = main(["run", str(ROOT / "examples" / "corridor.toml"), "--out", str(out), "--no-plots"])
    summary = json.loads((out / "summary.json").read_text())
    assert code == 0 and summary["status"] == "reached"   # up the gap to within OMPL's tolerance
    assert summary["clearance_kept"] and summary["domain_kept"] and summary["lyapunov_nonincreasing"]
    x, y = summary["final_end_effector"]
    assert 0.256 < x < 0.625 and y > 0.45   # up in the gap between the blocks
    assert math.dist((x, y), (0.59375, 0.5)) < 1e-3
    # with the small xi of the first version, the floor (eq. 8') holds it 0.065 off the goal
    sc = armnav.load_scenario(ROOT / "examples" / "corridor.toml")
    low = armnav.simulate(sc.replace(control=replace(sc.control, xi=0.01)))
    assert low.status == "stalled" and 0.03 < math.dist(low.final_end_effector, (0.59375, 0.5)) < 0.1


def test_examples_corridor_is_ompls_corridor():
    sc = armnav.load_scenario(ROOT / "examples" / "corridor.toml")
    pb = ompl_problems.corridor(10)
    assert sc == armnav.from_dict(ompl_problems.tables(pb, gain=500.0, xi=1.0, t_final=100.0))
    assert sc.arm.n == 10 and sc.arm.self_collision and len(sc.polygons) == 2 and sc.workspace is not None


@pytest.mark.slow
def test_sweep_runs_through_a_polygon_world(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(toml_text(wall_world()) + '\n[sweep]\nsamples = 3\nseed = 2\nvary = ["initial_angles", "xi"]\n'
                 '[sweep.ranges]\nxi = [1e-3, 1e-2, "log"]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(p), "--out", str(out), "--workers", "1", "--no-plots"]) == 0
    rows = (out / "sweep.csv").read_text().strip().splitlines()
    assert len(rows) == 4
    assert json.loads((out / "summary.json").read_text())["runs_planned"] == 3
