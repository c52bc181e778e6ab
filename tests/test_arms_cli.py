"""What a user sees of a run of several arms (MATH.md section 11): `armnav run` on an `[[arms]]`
file writes what a one-arm run writes (every arm in summary.json and trajectory.csv, the
figures, the animation, report.html), `armnav example --arms` writes the examples, `armnav
sweep` varies every arm's pose, and the commands that take one arm refuse in one line before
any work."""

import csv
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

import armnav
from armnav.scenario.arms import ArmsScenario, parse_arms, three_arm_example, two_arm_example
from armnav.cli.commands import main
from armnav.core.clearance import distances

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
METHOD = "auto"   # the compiled kernel (tests/test_arms.py checks that SciPy agrees)


def _file(tmp_path, sc, name="arms.toml", **simulation):
    data = sc.to_dict()
    data["simulation"].update(method=METHOD, **simulation)
    path = tmp_path / name
    from armnav.scenario.toml_writer import toml_text
    path.write_text(toml_text(data))
    return path


@pytest.fixture(scope="module")
def two_run(tmp_path_factory):
    """`armnav run` on the two-arm example with every output asked for."""
    tmp = tmp_path_factory.mktemp("two")
    path = _file(tmp, two_arm_example())
    out = tmp / "out"
    code = main(["run", str(path), "--out", str(out), "--animate", "--fps", "4", "--duration", "2", "--html",
                 "--no-progress"])
    return code, out, armnav.load_scenario(path)


def test_example_files_are_what_armnav_example_writes(tmp_path, capsys):
    assert main(["example", "--arms"]) == 0
    text = capsys.readouterr().out
    assert text == (EXAMPLES / "two_arms.toml").read_text()
    assert parse_arms(tomllib.loads(text)).to_dict() == two_arm_example().to_dict()
    out = tmp_path / "three.toml"
    assert main(["example", "--arms", "3", "--out", str(out)]) == 0
    assert out.read_text() == (EXAMPLES / "three_arms.toml").read_text()
    sc = armnav.load_scenario(EXAMPLES / "three_arms.toml")
    assert isinstance(sc, ArmsScenario) and sc.n_arms == 3 and sc.link_radii == (0.1, 0.1, 0.1)
    with pytest.raises(SystemExit) as exc:   # argparse: only 2 or 3
        main(["example", "--arms", "4"])
    assert exc.value.code == 2


@pytest.mark.slow
def test_run_writes_every_arm(two_run):
    code, out, sc = two_run
    assert code == 0
    names = {p.name for p in out.iterdir()}
    assert {"summary.json", "trajectory.csv", "workspace.png", "angles.png", "lyapunov.png", "animation.gif",
            "report.html", ".armnav-outputs.json"} <= names
    owners = json.loads((out / ".armnav-outputs.json").read_text())["owners"]
    assert "trajectory.csv" in owners["run"] and "report.html" in owners["run"]
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "reached" and s["n_arms"] == 2 and len(s["arms"]) == 2
    assert all(a["status"] == "reached" for a in s["arms"])
    rows = list(csv.reader((out / "trajectory.csv").open()))
    head = rows[0]
    assert head[:2] == ["t", "L"]
    for a in (1, 2):
        assert [f"arm{a}_{c}" for c in ("mode", "x", "y", "phi_1", "phi_2", "phi_3", "L")] == \
            [h for h in head if h.startswith(f"arm{a}_")]
    data = np.array(rows[1:], float)
    col = {h: i for i, h in enumerate(head)}
    # the CSV's own numbers: L is the sum of the L_a, every link clear of the other arm's points
    assert np.allclose(data[:, col["L"]], data[:, col["arm1_L"]] + data[:, col["arm2_L"]], rtol=1e-9)
    pos = [sc.arms[a].arm.chain.positions(data[:, [col[f"arm{a + 1}_phi_{i}"] for i in (1, 2, 3)]]) for a in (0, 1)]
    gap = min(np.min(distances(pos[a], pos[1 - a][:, None, :, :])) for a in (0, 1)) - 0.2
    assert gap > 0 and gap >= s["min_arm_clearance"] - 1e-9   # the summary's minimum counts every step too
    assert np.allclose(pos[0][:, -1], data[:, [col["arm1_x"], col["arm1_y"]]], atol=1e-9)


@pytest.mark.slow   # two_run: `armnav run` with the figures, a GIF and the report
def test_report_html_carries_every_arm(two_run):
    _, out, sc = two_run
    page = (out / "report.html").read_text()
    boot = page.split('id="armnav-boot">', 1)[1].split("</script>", 1)[0]
    run = json.loads(boot)["run"]
    assert run["n_arms"] == 2 and len(run["arms"]) == 2
    for a, rec in enumerate(run["arms"]):
        assert len(rec["joint_positions"]) == run["frames"] and len(rec["joint_positions"][0]) == 8
        assert rec["scenario"]["target"]["center"] == list(sc.arms[a].target.center)
        assert rec["status"] == "reached"
    assert run["arm_clearance_min"]["value"] > 0


def test_run_refuses_unreachable_arms(tmp_path, capsys):
    data = two_arm_example().to_dict()
    data["arms"][1]["target"]["center"] = [40.0, 0.0]
    bad = tmp_path / "far.toml"
    from armnav.scenario.toml_writer import toml_text
    bad.write_text(toml_text(data))
    assert main(["run", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "arms[1].target" in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def _one_arm_files(tmp_path):
    """The paper example as an [arm] file and as a one-arm [[arms]] file (K = 1)."""
    from armnav.scenario.toml_writer import toml_text
    sc = armnav.paper_example(t_final=2.0)
    d = sc.to_dict()
    arm = dict(d["arm"])
    arm.update(gain=d["control"].pop("gain"), landmarks=d["landmarks"], target=d["target"])
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    one, multi = tmp_path / "a" / "arm.toml", tmp_path / "b" / "arm.toml"   # one name: the exports carry it
    one.write_text(sc.to_toml())
    multi.write_text(toml_text({"arms": [arm], "control": d["control"], "simulation": d["simulation"]}))
    return one, multi


def test_one_arm_arms_file_runs_through_the_one_arm_commands(tmp_path, capsys):
    """K = 1 is the arm's own scenario: export and --trajectory give the [arm] file's files, byte
    for byte (several arms are refused, above)."""
    one, multi = _one_arm_files(tmp_path)
    for name, path in (("a", one), ("b", multi)):
        assert main(["export", str(path), "--urdf", str(tmp_path / name / "arm.urdf")]) == 0
        assert main(["export", str(path), "--mjcf", str(tmp_path / name / "arm.xml")]) == 0
        assert main(["run", str(path), "--out", str(tmp_path / name / "run"), "--no-plots", "--no-progress",
                     "--trajectory", str(tmp_path / name / "traj.json")]) in (0, 1)
    capsys.readouterr()
    for f in ("arm.urdf", "arm.xml", "traj.json", "traj.csv"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    # trajectory.csv of [[arms]] names each arm's columns arm1_...: the same numbers
    import csv
    ra, rb = (list(csv.DictReader((tmp_path / n / "run" / "trajectory.csv").open())) for n in ("a", "b"))
    assert len(ra) == len(rb) > 10
    for x, y in zip(ra, rb):
        assert x["t"] == y["t"] and all(x[k] == y[f"arm1_{k}"] for k in x if k.startswith("phi_"))


@pytest.mark.slow
@pytest.mark.process
def test_one_arm_arms_file_plans_as_the_one_arm_file(tmp_path, capsys):
    one, multi = _one_arm_files(tmp_path)
    codes = [main(["plan", str(p), "--out", str(tmp_path / f"plan-{i}"), "--budget-s", "0"])
             for i, p in enumerate((one, multi))]
    capsys.readouterr()
    assert codes[0] == codes[1]
    ja, jb = (json.loads((tmp_path / f"plan-{i}" / "plan.json").read_text()) for i in (0, 1))
    assert ja["status"] == jb["status"] and ja.get("time_to_target") == jb.get("time_to_target")


@pytest.mark.slow
@pytest.mark.process
def test_one_arm_arms_file_searches_as_the_one_arm_file(tmp_path, capsys):
    """With a search (a pose the paper's controller does not get through, the paper's attractor):
    the same trials, the same automatic landmarks, the same planned run; planned.toml keeps the
    file's form (its landmarks in [[arms.landmarks]], auto = true)."""
    from armnav.scenario import sampling
    from armnav.scenario.toml_writer import toml_text
    base = armnav.paper_example()
    sc = sampling.with_values(base, sampling.pose_values(sampling.random_poses(base, 2, 7, 0.03)[1]))
    d = sc.to_dict()
    arm = dict(d["arm"])
    arm.update(gain=d["control"].pop("gain"), landmarks=d["landmarks"], target=d["target"])
    one, multi = tmp_path / "one.toml", tmp_path / "multi.toml"
    one.write_text(sc.to_toml())
    multi.write_text(toml_text({"arms": [arm], "control": d["control"], "simulation": d["simulation"]}))
    opts = ["--budget-s", "600", "--max-trials", "40", "--attractor", "target", "--no-plots"]
    codes = [main(["plan", str(p), "--out", str(tmp_path / f"plan-{i}"), *opts]) for i, p in enumerate((one, multi))]
    capsys.readouterr()
    ja, jb = (json.loads((tmp_path / f"plan-{i}" / "plan.json").read_text()) for i in (0, 1))
    assert ja["attempts"][0]["status"] != "reached"                # it had to search
    assert codes == [0, 0] and ja["reached"] and jb["reached"] and ja["auto_landmarks"]
    for att in ja["attempts"] + jb["attempts"]:   # the composite's message names the arm it is about
        att.pop("why")
    for key in ("attempts", "auto_landmarks", "trials", "status", "reason"):
        assert ja[key] == jb[key], key
    planned = [tomllib.loads((tmp_path / f"plan-{i}" / "planned.toml").read_text()) for i in (0, 1)]
    assert "arm" in planned[0] and len(planned[1]["arms"]) == 1
    assert planned[0]["landmarks"] == planned[1]["arms"][0]["landmarks"]
    assert any(lm.get("auto") is True for lm in planned[1]["arms"][0]["landmarks"])
    ra, rb = (list(csv.DictReader((tmp_path / f"plan-{i}" / "trajectory.csv").open())) for i in (0, 1))
    assert len(ra) == len(rb) > 10
    assert all(x["t"] == y["t"] and all(x[k] == y[f"arm1_{k}"] for k in x if k.startswith("phi_"))
               for x, y in zip(ra, rb))


def _posed(sc, angles):
    """``sc`` with every arm's initial angles replaced."""
    from dataclasses import replace
    for a, q in enumerate(angles):
        arm = sc.arms[a]
        sc = sc.replace_arm(a, arm.replace(arm=replace(arm.arm, initial_angles=tuple(q))))
    return sc


@pytest.mark.slow
@pytest.mark.process
def test_plan_gives_a_stuck_arm_of_two_escape_landmarks(tmp_path, capsys):
    """K = 2 end to end: from these poses the two-arm example stalls as given; `armnav plan`
    searches on the composite, writes the stuck arm's automatic landmarks into its
    [[arms.landmarks]] (auto = true), and `armnav run planned.toml` reaches with them."""
    sc = _posed(armnav.load_scenario(EXAMPLES / "two_arms.toml"), [[1.255, 1.173, 0.619], [2.736, 2.704, 1.23]])
    path = tmp_path / "two.toml"
    path.write_text(sc.to_toml())
    code = main(["plan", str(path), "--out", str(tmp_path / "plan"), "--budget-s", "120", "--max-trials", "30",
                 "--no-plots"])
    out = capsys.readouterr().out
    info = json.loads((tmp_path / "plan" / "plan.json").read_text())
    assert info["attempts"][0]["stage"] == "given" and info["attempts"][0]["status"] != "reached"
    assert code == 0 and info["reached"], info["reason"]
    assert info["auto_landmarks"] and "auto landmarks: arm" in out
    planned = tomllib.loads((tmp_path / "plan" / "planned.toml").read_text())
    for lm in info["auto_landmarks"]:
        table = planned["arms"][lm["arm"] - 1]["landmarks"][lm["position"]]
        assert table.get("auto") is True and table["center"] == lm["center"]
    users = [[lm for lm in arm.get("landmarks", []) if not lm.get("auto")] for arm in planned["arms"]]
    assert users == [arm.get("landmarks", []) for arm in sc.to_dict()["arms"]]   # the user's, in order
    assert main(["run", str(tmp_path / "plan" / "planned.toml"), "--out", str(tmp_path / "run"), "--no-plots",
                 "--no-progress"]) == 0
    capsys.readouterr()
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["status"] == "reached" and s["lyapunov_nonincreasing"] and s["domain_kept"]
    assert all(len(arm["switch_times"]) == len(a.get("landmarks", []))
               for arm, a in zip(s["arms"], planned["arms"]))


@pytest.mark.slow
def test_tune_of_two_arms_through_the_command(tmp_path, capsys):
    """Issue 25: `armnav tune` takes several arms (it refused them): every arm's gain is written
    back into its [[arms]] table, and `armnav run` takes best.toml."""
    pytest.importorskip("optuna")
    path = _file(tmp_path, two_arm_example())
    from armnav.scenario.toml_writer import toml_text
    data = tomllib.loads(path.read_text())
    data["tune"] = {"eval_poses": 1, "ranges": {"gain": [0.5, 4.0]}}
    path.write_text(toml_text(data))
    out = tmp_path / "tuned"
    code = main(["tune", str(path), "--trials", "2", "--poses", "1", "--workers", "1", "--t-final", "3",
                 "--out", str(out)])
    assert code in (0, 1), capsys.readouterr().err
    report = json.loads((out / "report.json").read_text())
    best = armnav.load_scenario(out / "best.toml")
    assert [a.control.gain for a in best.arms] == [report["params"]["best"][f"arm{a}_gain"] for a in (1, 2)]
    assert main(["run", str(out / "best.toml"), "--t-final", "0.5", "--no-plots", "--no-progress",
                 "--out", str(tmp_path / "run")]) in (0, 1)


@pytest.mark.slow
def test_sweep_varies_every_arms_pose(tmp_path, capsys):
    path = _file(tmp_path, two_arm_example(), t_final=30.0)
    out = tmp_path / "sweep"
    code = main(["sweep", str(path), "--samples", "4", "--workers", "1", "--seed", "3", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert len(rows) == 4
    sc = armnav.load_scenario(path)
    from armnav.scenario.sampling import state_bounds
    for row in rows:
        for a, arm in enumerate(sc.arms):
            q = np.array([float(row[f"arm{a + 1}_phi_{i}"]) for i in (1, 2, 3)])
            lo, hi = state_bounds(arm, 0.05).T
            assert np.all((lo <= q) & (q <= hi))
        # the drawn starts do not overlap: every link clear of the other arm's points by r_a + r_b
        pos = [sc.arms[a].arm.chain.positions(np.array([float(row[f"arm{a + 1}_phi_{i}"]) for i in (1, 2, 3)]))
               for a in (0, 1)]
        assert np.min(distances(pos[0], pos[1])) > 0.2 and np.min(distances(pos[1], pos[0])) > 0.2
        assert row["status"] in ("reached", "stalled", "timeout", "failed") and row["error"] == ""
    s = json.loads((out / "summary.json").read_text())
    assert s["runs"] == 4 and s["columns"][0] == "arm1_phi_1"
    # each arm's own outcome: an arm reached in every run where the pair did, counts summing to the runs
    assert len(s["arms"]) == 2
    for arm in s["arms"]:
        assert sum(arm["status_counts"].values()) == 4
        assert arm["status_counts"]["reached"] >= s["status_counts"]["reached"]
    assert "arm 1:" in capsys.readouterr().out
    assert (out / "basin.png").stat().st_size > 0 and (out / "success_rate.png").stat().st_size > 0
    from armnav.studies.sweep import figure_columns   # basin.png: arm 1's first joint against arm 2's
    assert figure_columns(sc, s["columns"])[:2] == ["arm1_phi_1", "arm2_phi_1"]
    assert sorted(figure_columns(sc, s["columns"])) == sorted(s["columns"])
    # same seed, same rows
    again = tmp_path / "again"
    assert main(["sweep", str(path), "--samples", "4", "--workers", "1", "--seed", "3", "--out", str(again),
                 "--no-plots"]) == 0
    assert [r["arm2_phi_3"] for r in csv.DictReader((again / "sweep.csv").open())] == [r["arm2_phi_3"] for r in rows]


def test_sweep_of_several_arms_varies_poses_only(tmp_path, capsys):
    path = _file(tmp_path, two_arm_example())
    assert main(["sweep", str(path), "--vary", "landmarks", "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err
    assert "`sweep.vary`" in err and "'landmarks'" in err
    data = two_arm_example().to_dict()
    data["sweep"] = {"vary": ["gain"], "ranges": {"gain": [0.5, 2.0]}}
    from armnav.support.errors import ScenarioError
    with pytest.raises(ScenarioError, match="sweep.vary"):   # checked when the file is loaded, as for one arm
        armnav.from_dict(data)


@pytest.mark.filterwarnings("ignore::armnav.support.errors.OrderingWarning")
def test_apply_rejects_overlapping_starts():
    from armnav.support.errors import ScenarioError
    from armnav.scenario.sampling import apply
    sc = two_arm_example()
    # arm 2 folded back over arm 1's base
    with pytest.raises(ScenarioError, match="overlap at the start"):
        apply(sc, {"arm2_phi_1": 2.9, "arm2_phi_2": 0.0, "arm2_phi_3": 0.0, "arm1_phi_1": 0.3,
                   "arm1_phi_2": 0.0, "arm1_phi_3": 0.0})


# -- figures -------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def three_result():
    return armnav.simulate(three_arm_example(method=METHOD))


def test_three_arms_reach_apart(three_result):
    r = three_result
    assert r.status == "reached" and r.n_arms == 3 and r.min_arm_clearance > 0
    pos = r.joint_positions()
    for a in range(3):
        for b in range(3):
            if a != b:
                assert np.min(distances(pos[a], pos[b][:, None, :, :])) > 0.2


@pytest.fixture(scope="module")
def obstacle_result():
    """The two arms with an obstacle below them: the figures' obstacle panel."""
    data = two_arm_example(method=METHOD).to_dict()
    data["obstacles"] = [{"center": [1.75, -0.9], "radius": 0.3}]
    return armnav.simulate(parse_arms(data))


@pytest.mark.parametrize("figure", ["workspace", "angles", "lyapunov"])
def test_figures_with_an_obstacle_fit(obstacle_result, figure):
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    from test_figure_layout import layout_problems
    from armnav.present import figures as plotting
    fig = getattr(plotting, figure)(obstacle_result)
    try:
        assert not layout_problems(fig)
        if figure == "lyapunov":   # L, margins, arm-to-arm clearance, obstacle clearance
            assert len(fig.axes) == 4 and "obstacle" in fig.axes[3].get_title()
        if figure == "workspace":
            assert "O1" in [t.get_text() for t in fig.axes[0].texts]
    finally:
        matplotlib.pyplot.close(fig)


@pytest.mark.parametrize("figure", ["workspace", "angles", "lyapunov"])
def test_figures_of_several_arms_fit_and_legends_hide_nothing(three_result, figure):
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    from test_figure_layout import layout_problems
    from armnav.present import figures as plotting
    fig = getattr(plotting, figure)(three_result)
    try:
        assert not layout_problems(fig)
        texts = [t.get_text() for ax in fig.axes for t in ax.texts] + [ax.get_title() for ax in fig.axes]
        if figure == "workspace":   # every arm's own landmarks and target, labelled per arm
            assert {"arm 1 LM1", "arm 1 target", "arm 2 target", "arm 3 target"} <= set(texts)
            colours = {tuple(np.round(line.get_color() if isinstance(line.get_color(), tuple) else
                                      matplotlib.colors.to_rgb(line.get_color()), 3))
                       for line in fig.axes[0].lines if line.get_label().endswith("end-effector path")}
            assert len(colours) == 3
        if figure == "angles":
            assert len(fig.axes) == 3 and all(t.startswith(f"arm {a + 1}:") for a, t in
                                              enumerate(ax.get_title() for ax in fig.axes))
        if figure == "lyapunov":
            labels = [line.get_label() for line in fig.axes[0].lines]
            assert labels[:4] == ["L = sum of L_a", "L_1 (arm 1)", "L_2 (arm 2)", "L_3 (arm 3)"]
    finally:
        matplotlib.pyplot.close(fig)


def test_animation_moves_every_arm(three_result):
    pytest.importorskip("matplotlib")
    from armnav.present.animation import Movie, choose_warp
    movie = Movie(three_result, choose_warp(three_result), 5, dpi=40)
    assert len(movie._arms) == 3
    movie.draw(4)
    for a, line in enumerate(movie._arms):   # the last frame is every arm at its end
        x, y = line.get_data()
        assert np.allclose([x[-1], y[-1]], three_result.arms[a].end_effector[-1], atol=1e-6)
    assert movie._label.get_text().count("arm ") == 3
    first = movie.render(0)
    movie.freeze()
    after = movie.render(0)   # as tests/test_animation.py: the same but where moving arms pass over labels
    differ = np.count_nonzero(np.any(first != after, axis=-1))
    shifted = np.count_nonzero(np.any(first[1:] != after[:-1], axis=-1))
    assert differ <= 0.015 * first.shape[0] * first.shape[1] and differ < shifted / 5


# -- the viewer and report.html ---------------------------------------------------------------

def _request(srv, path, body=None):
    import urllib.error
    import urllib.request
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(srv.url + path, data=data, headers={"content-type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=300) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


@pytest.mark.slow
@pytest.mark.process   # the viewer's worker
def test_viewer_serves_and_runs_several_arms(three_result):
    pytest.importorskip("starlette")
    pytest.importorskip("uvicorn")
    from armnav.viewer.server import Running
    sc = three_result.scenario
    with Running(sc, budget=60.0) as srv:
        status, served = _request(srv, "api/scenario")
        assert status == 200 and len(served["arms"]) == 3
        status, run = _request(srv, "api/simulate", {"scenario": served})
    assert status == 200, run
    assert run["status"] == "reached" and run["n_arms"] == 3 and len(run["arms"]) == 3
    t = np.array(run["t"])
    assert len(run["lyapunov"]) == len(run["arm_clearance"]) == run["frames"] == len(t)
    for a, rec in enumerate(run["arms"]):
        # every frame is that arm's dense output at that time, to the payload's rounding
        pts = np.array(rec["joint_positions"]).reshape(len(t), 4, 2)
        want = sc.arms[a].arm.chain.positions(three_result.arms[a].at(t))
        np.testing.assert_allclose(pts, want, atol=1e-3)
        assert rec["scenario"]["target"] == json.loads(json.dumps(sc.arms[a].to_dict()["target"]))
        assert rec["switch_times"] == pytest.approx(three_result.arms[a].switch_times)
    low = min(v for v in run["arm_clearance"] if v is not None)   # 4 significant digits in the payload
    assert low >= run["arm_clearance_min"]["value"] * (1 - 1e-3)


@pytest.mark.browser
@pytest.mark.slow
@pytest.mark.process   # the viewer's worker
def test_report_and_viewer_draw_every_arm_in_a_browser(three_result, tmp_path):
    import os
    import shutil
    sync_api = pytest.importorskip("playwright.sync_api")
    pytest.importorskip("starlette")
    chromium = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)
    if chromium is None:
        pytest.skip("no chromium on this machine")
    from armnav.viewer.page import write_report
    from armnav.viewer.server import Running
    report = write_report(three_result, tmp_path / "report.html")
    with sync_api.sync_playwright() as p, Running(three_result.scenario, budget=60.0) as srv:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox", "--disable-gpu"])
        for url in (report.as_uri(), srv.url):
            page = browser.new_page()
            errors = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(url)
            page.wait_for_function("document.body.dataset.runs >= '1'", timeout=120_000)
            page.evaluate("window.armnav.seek(1)")
            for a in range(3):   # every arm at its end, in its own colour
                links = page.get_by_test_id(f"arm-{a + 1}")
                xy = np.array([list(map(float, p.split(","))) for p in links.get_attribute("points").split()])
                assert len(xy) == 4
                assert links.get_attribute("stroke") == ["#1f77b4", "#d62728", "#2ca02c"][a]
                assert page.get_by_test_id(f"arm-{a + 1}-target").count() == 1
            assert page.get_by_test_id("arm-1-landmark-1").count() == 1
            assert page.get_by_test_id("plot-arm-clearance").count() == 1
            assert "arm 3: mode 1" in page.get_by_test_id("clock").text_content()
            if url == srv.url:   # the form is one arm's only: a note; dragging arm 2's target re-runs
                assert page.get_by_test_id("arms-note").count() == 1
                assert page.get_by_test_id("arm-3-fields").count() == 1
                before = page.evaluate("window.armnav.scenario.arms[1].target.center")
                box = page.get_by_test_id("arm-2-target").bounding_box()
                x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
                page.mouse.move(x, y)
                page.mouse.down()
                for k in range(1, 6):
                    page.mouse.move(x + 4 * k, y - 2 * k)
                page.mouse.up()
                page.wait_for_function("+document.body.dataset.runs >= 2", timeout=120_000)
                after = page.evaluate("window.armnav.scenario.arms[1].target.center")
                assert after[0] > before[0] and after[1] > before[1]
                run = page.evaluate("window.armnav.run")
                assert run["arms"][1]["scenario"]["target"]["center"] == after and run["n_arms"] == 3
                # a field of one arm: a bad value is the CLI's one line beside it, a good one re-runs
                field = page.get_by_test_id("field-arms[0].link_radius")
                field.fill("-1")
                field.dispatch_event("change")
                page.wait_for_function("document.body.dataset.state === 'idle' && +document.body.dataset.done >= 3",
                                       timeout=120_000)
                assert "arms[0].link_radius" in page.get_by_test_id("error-arms[0].link_radius").text_content()
                field.fill("0.05")
                field.dispatch_event("change")
                page.wait_for_function("+document.body.dataset.runs >= 3", timeout=120_000)
                assert page.evaluate("window.armnav.run")["summary"]["link_radii"][0] == 0.05
                assert page.get_by_test_id("error-arms[0].link_radius").text_content() == ""
            assert not errors, errors
            page.close()
        browser.close()
