"""A scenario armnav writes holds every table it read: load -> write -> load is the identity
(a property test over generated scenarios with [physics], [sweep] and [tune]), and every
command gives a file's tables the same verdict."""

import json
import tomllib

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import armnav
from armnav.cli.commands import main

N = 6   # the paper's arm

pos = st.floats(1e-3, 10.0, allow_nan=False)
per_link = st.one_of(pos, st.lists(pos, min_size=N, max_size=N))
text = st.text(st.characters(blacklist_categories=("Cs",)), min_size=1, max_size=12)


@st.composite
def physics(draw):
    t = {}
    mass = draw(st.sampled_from(["none", "density", "masses"]))
    if mass == "density":
        t["density"] = draw(pos)
    elif mass == "masses":
        t["masses"] = draw(per_link)
    for key in ("link_radius", "servo_gain", "torque_limit"):
        if draw(st.booleans()):
            t[key] = draw(per_link)
    if draw(st.booleans()):
        t["damping"] = draw(st.one_of(st.just(0), per_link))
    if draw(st.booleans()):
        t["control_rate"] = draw(st.floats(1.0, 5000.0))
    if draw(st.booleans()):
        t["timestep"] = draw(st.floats(1e-5, 0.1))
    if draw(st.booleans()):
        t["gravity"] = draw(st.lists(st.floats(-20, 20), min_size=3, max_size=3))
    return t


@st.composite
def sweep(draw):
    t = {"samples": draw(st.integers(1, 10 ** 6)), "seed": draw(st.integers(0, 2 ** 40))}
    vary = draw(st.lists(st.sampled_from(["initial_angles", "landmarks", "target", "attractor", "xi"]),
                         min_size=1, max_size=4, unique=True))
    t["vary"] = vary
    if "xi" in vary or draw(st.booleans()):
        lo = draw(st.floats(1e-5, 1e-2))
        t["ranges"] = {"xi": draw(st.sampled_from([[lo, lo * 10], [lo, lo * 10, "log"]]))}
    t["landmark_jitter"] = draw(st.floats(0.01, 2.0))
    if draw(st.booleans()):
        t["angle_inset"] = draw(st.floats(0.0, 0.1))
    if draw(st.booleans()):
        t["attractors"] = draw(st.sampled_from([["target"], ["landmark", "target"]]))
    return t


@st.composite
def tune(draw):
    t = {"trials": draw(st.integers(0, 500)), "study": draw(text)}
    if draw(st.booleans()):
        t["ranges"] = {"gain": draw(st.one_of(st.floats(0.01, 0.2), st.just([0.02, 0.09]))), "eta": [0.001, 0.9]}
    if draw(st.booleans()):
        t["attractor"] = draw(st.sampled_from(["target", ["target", "landmark"]]))
    if draw(st.booleans()):
        t["t_final"] = draw(st.floats(1.0, 1e4))
    return t


@st.composite
def scenario_tables(draw):
    d = armnav.paper_example().to_dict()
    d["control"]["xi"] = draw(st.floats(1e-4, 1.0))
    d["control"]["gain"] = draw(st.one_of(st.floats(0.01, 0.2), st.lists(st.floats(0.01, 0.2), min_size=N,
                                                                            max_size=N)))
    d["control"]["attractor"] = draw(st.sampled_from(["target", "landmark"]))
    if draw(st.booleans()):
        d["control"]["max_joint_speed"] = draw(st.floats(0.1, 10.0))
    d["simulation"]["t_final"] = draw(st.floats(0.1, 1e4))
    d["simulation"]["stop_on_stall"] = draw(st.booleans())
    for name, strategy in (("physics", physics()), ("sweep", sweep()), ("tune", tune())):
        if draw(st.booleans()):
            d[name] = draw(strategy)
    return d


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario_tables())
def test_load_write_load_is_the_identity(data):
    sc = armnav.from_dict(data)
    text = sc.to_toml()
    back = armnav.from_dict(tomllib.loads(text))
    assert back == sc
    assert back.to_dict() == sc.to_dict()
    for name in ("physics", "sweep", "tune"):
        assert back.tables.get(name) == data.get(name)     # kept as read, key for key
    assert back.to_toml() == text


def _with_tables():
    d = armnav.paper_example(t_final=0.5).to_dict()
    d["physics"] = {"density": 700.0, "control_rate": 250.0, "gravity": [0.0, -9.81, 0.0]}
    d["sweep"] = {"samples": 7, "vary": ["initial_angles", "xi"], "ranges": {"xi": [1e-4, 1e-2, "log"]}}
    d["tune"] = {"trials": 3, "study": "mine", "ranges": {"xi": [1e-4, 1e-2]}}
    return d


@pytest.mark.slow
def test_planned_and_best_toml_and_the_viewer_keep_every_table(tmp_path):
    d = _with_tables()
    src = tmp_path / "s.toml"
    src.write_text(armnav.scenario.toml_writer.toml_text(d))
    assert main(["plan", str(src), "--out", str(tmp_path / "p"), "--budget-s", "0", "--no-plots"]) in (0, 1)
    planned = tomllib.loads((tmp_path / "p" / "planned.toml").read_text())
    for name in ("physics", "sweep", "tune"):
        assert planned[name] == d[name]
    pytest.importorskip("optuna")
    assert main(["tune", str(src), "--out", str(tmp_path / "t"), "--trials", "1", "--poses", "1",
                 "--workers", "1"]) == 0
    best = tomllib.loads((tmp_path / "t" / "best.toml").read_text())
    for name in ("physics", "sweep", "tune"):
        assert best[name] == d[name]
    from armnav.viewer.worker import handle
    code, body = handle({"kind": "load", "toml": src.read_text()})
    assert code == 200
    code, body = handle({"kind": "toml", "scenario": json.loads(body)["scenario"]})
    assert code == 200
    down = tomllib.loads(json.loads(body)["toml"])
    for name in ("physics", "sweep", "tune"):
        assert down[name] == d[name]


@pytest.mark.parametrize("bad, message", [
    ({"physics": {"density": -1}}, "`physics.density` must be > 0"),
    ({"physics": {"masses": [1.0, 2.0]}}, "physics.masses"),
    ({"sweep": {"samples": 0}}, "`sweep.samples`"),
    ({"tune": {"study": ""}}, "`tune.study`"),
])
def test_every_command_gives_the_tables_the_same_verdict(tmp_path, capsys, bad, message):
    d = armnav.paper_example(t_final=0.5).to_dict()
    d.update(bad)
    src = tmp_path / "bad.toml"
    src.write_text(armnav.scenario.toml_writer.toml_text(d))
    for argv in (["run", str(src), "--out", str(tmp_path / "r")],
                 ["plan", str(src), "--out", str(tmp_path / "p"), "--budget-s", "0"],
                 ["export", str(src), "--urdf", str(tmp_path / "a.urdf")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err, (argv, err)
    assert not any(p.name in ("r", "p", "a.urdf") for p in tmp_path.iterdir())
    from armnav.viewer.worker import handle
    code, body = handle({"kind": "load", "toml": src.read_text()})
    assert code == 422 and message in json.loads(body)["error"]


def test_tables_given_in_python_round_trip_too():
    import numpy as np
    sc = armnav.paper_example().replace(tables={"physics": {"gravity": (0.0, np.float64(-9.81), 0.0),
                                                            "masses": np.float64(2.0)}})
    assert armnav.from_dict(tomllib.loads(sc.to_toml())) == sc
    with pytest.raises(armnav.ScenarioError, match="`tables`"):
        armnav.paper_example().replace(tables={"phisics": {}})
