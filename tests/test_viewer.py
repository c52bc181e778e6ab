"""The viewer's server, API, payload, form schema and report.html, without a browser
(tests/test_viewer_browser.py drives the page)."""

import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
import tomllib
import urllib.error
import urllib.request
from dataclasses import dataclass

import numpy as np
import pytest

import armnav
from armnav.present.animation import choose_warp
from armnav.core.kinematics import joint_positions
from armnav.scenario.loading import from_dict

pytest.importorskip("starlette")
pytest.importorskip("uvicorn")

from armnav.viewer import form  # noqa: E402
from armnav.viewer.page import report_html, write_report  # noqa: E402
from armnav.viewer.payload import MAX_COORDINATES, frame_count, run_payload, to_json  # noqa: E402
from armnav.viewer.server import MAX_BODY, Running, exposure_note  # noqa: E402

BUDGET = 1.0     # seconds, for the budget test; the others have the default (10)


@pytest.fixture(scope="module")
def server():
    """The viewer on a free port; it starts its worker, a fresh Python: its tests are slow, process."""
    with Running() as srv:
        yield srv


def request(srv, path, body=None, *, raw=None, method=None):
    data = raw if raw is not None else None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(srv.url + path, data=data, method=method,
                                 headers={"content-type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


def as_json(obj):
    return json.loads(json.dumps(obj))


# -- the API --------------------------------------------------------------------------------

@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_get_scenario_is_the_served_scenario_as_its_toml_tables(server, paper):
    status, sc = request(server, "api/scenario")
    assert status == 200
    assert sc == as_json(paper.to_dict())
    assert from_dict(sc) == paper


@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_simulate_answers_the_run_of_armnav_simulate(server, paper, paper_reach):
    status, run = request(server, "api/simulate", {"scenario": paper.to_dict()})
    assert status == 200
    assert run["status"] == "reached" == paper_reach.status
    assert run["message"] == paper_reach.message
    np.testing.assert_allclose(run["switch_times"], paper_reach.switch_times, rtol=1e-12)
    assert run["summary"] == as_json(paper_reach.summary())
    k = run["frames"]
    assert k == frame_count(6) and len(run["t"]) == len(run["angles"]) == len(run["joint_positions"]) == k
    t = np.array(run["t"])
    assert t[0] == 0 and t[-1] == pytest.approx(500.0) and np.all(np.diff(t) > 0)
    # every frame is the run's dense output at that time, to the rounding of the payload
    np.testing.assert_allclose(run["angles"], paper_reach.at(t), atol=2e-6)
    pts = np.array(run["joint_positions"]).reshape(k, 7, 2)
    arm = paper.arm
    np.testing.assert_allclose(pts, joint_positions(np.array(arm.base), np.array(arm.lengths), paper_reach.at(t)),
                               atol=1e-3)
    np.testing.assert_allclose(pts[:, -1], run["end_effector"], atol=0)
    np.testing.assert_allclose(pts[:, 0], np.broadcast_to(arm.base, (k, 2)), atol=0)
    # modes: 1 at the start, h+1 at the end, forward only, switching where the run switched
    mode = np.array(run["mode"])
    assert mode[0] == 1 and mode[-1] == 5 and np.all(np.diff(mode) >= 0)
    for p, s in enumerate(paper_reach.switch_times, start=1):
        assert np.all(mode[t < s] <= p) and np.all(mode[t > s] > p)


def test_frames_follow_the_animation_time_scale(paper_reach):
    run = run_payload(paper_reach, frames=101)
    warp = choose_warp(paper_reach)
    u = np.array(run["u"])
    np.testing.assert_allclose(run["t"], warp(u), rtol=1e-6)
    assert warp.t_linear is not None       # the paper's run: linear start, log end
    ticks = run["time_scale"]
    assert ticks["t_linear"] == pytest.approx(warp.t_linear) and ticks["share"] == pytest.approx(warp.share)
    np.testing.assert_allclose(run["switch_u"], warp.inverse(paper_reach.switch_times))
    assert run["time_scale"]["describe"] == warp.describe()


def test_frame_count_keeps_long_arms_small():
    assert frame_count(6) == 400
    assert frame_count(6, 50) == 50
    n = 1000
    assert frame_count(n) * 2 * (n + 1) <= MAX_COORDINATES
    assert frame_count(20_000) == 2 and frame_count(10**6) == 2


def test_a_long_arms_per_frame_arrays_stay_within_the_budget():
    """40,000 links: 2 frames, every 5th joint drawn (and the end effector), within
    MAX_COORDINATES numbers; the end effector is the run's own."""
    n = 40_000
    rng = np.random.default_rng(0)
    sc = armnav.Scenario(
        arm=armnav.Arm(base=(0.0, 0.0), lengths=(1.0 / n,) * n,
                       initial_angles=(math.pi / 2, *rng.uniform(-1e-4, 1e-4, n - 1)), link1_limit=0.3,
                       joint_max=2.0),
        landmarks=(), target=armnav.Landmark((0.3, 0.7), 0.05, 0.1, name="target"),
        control=armnav.Control(xi=0.001, gain=0.05, tau=1e-5), simulation=armnav.Simulation(t_final=0.01))
    res = armnav.simulate(sc)
    run = run_payload(res)
    numbers = sum(len(a) for a in run["angles"]) + sum(len(p) for p in run["joint_positions"])
    assert numbers <= MAX_COORDINATES and run["frames"] == 2 and run["joint_stride"] == 5
    for k in range(2):
        pts = np.array(run["joint_positions"][k]).reshape(-1, 2)
        assert len(pts) == n // 5 + 1
        np.testing.assert_allclose(pts[-1], run["end_effector"][k])
        np.testing.assert_allclose(pts[0], sc.arm.base)
    assert run_payload(armnav.simulate(armnav.paper_example(t_final=5.0)))["joint_stride"] == 1


@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_frames_option(server, paper):
    status, run = request(server, "api/simulate", {"scenario": paper.to_dict(), "frames": 30})
    assert status == 200 and run["frames"] == 30 and len(run["lyapunov"]) == 30
    status, err = request(server, "api/simulate", {"scenario": paper.to_dict(), "frames": 1})
    assert status == 422 and "`frames`" in err["error"]


@pytest.mark.parametrize("edit, field", [
    (lambda d: d["target"].update(center=[100.0, 100.0]), "`target.center`"),
    (lambda d: d["control"].update(gain="abc"), "`control.gain`"),
    (lambda d: d["control"].update(foo=1), "`control.foo`"),
    (lambda d: d["landmarks"][1].update(radius=-1), "`LM2.radius`"),
    (lambda d: d["arm"].pop("lengths"), "`arm.lengths`"),
])
@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_invalid_scenario_is_422_with_the_cli_message(server, paper, edit, field):
    d = as_json(paper.to_dict())
    edit(d)
    with pytest.raises(armnav.ScenarioError) as exc:
        from_dict(d)
    status, err = request(server, "api/simulate", {"scenario": d})
    assert status == 422
    assert err == {"error": str(exc.value)}
    assert field in err["error"]


def test_cli_prints_the_same_message(tmp_path, paper, capsys):
    from armnav.cli.commands import main
    d = as_json(paper.to_dict())
    d["target"]["center"] = [100.0, 100.0]
    bad = tmp_path / "bad.toml"
    bad.write_text(paper.to_toml().replace("center = [4.0, 28.5]", "center = [100.0, 100.0]"))
    assert main(["run", str(bad), "--out", str(tmp_path / "o")]) == 2
    with pytest.raises(armnav.ScenarioError) as exc:
        from_dict(d)
    assert capsys.readouterr().err.strip() == f"armnav: error: {exc.value}"


@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_warnings_come_with_the_run(server, paper):
    d = as_json(paper.to_dict())
    d["landmarks"][0], d["landmarks"][1] = d["landmarks"][1], d["landmarks"][0]   # breaks Def. 3's ordering
    d["simulation"]["t_final"] = 5.0
    status, run = request(server, "api/simulate", {"scenario": d})
    assert status == 200 and len(run["warnings"]) == 1 and "Def. 3's ordering" in run["warnings"][0]
    d["control"]["switching"] = "paper"     # where the ordering is an error
    status, err = request(server, "api/simulate", {"scenario": d})
    assert status == 422 and "`landmarks` break Def. 3's ordering" in err["error"]


@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_rk4_leaving_the_domain_is_422(server, paper):
    d = as_json(paper.to_dict())
    d["simulation"].update(method="rk4", dt=0.01)
    status, err = request(server, "api/simulate", {"scenario": d})
    assert status == 422 and "would leave the domain D" in err["error"]


@pytest.mark.parametrize("raw, why", [
    (b"{not json", "malformed JSON"),
    (b"[1, 2]", "JSON object"),
    (b'{"nothing": 1}', '{"scenario"'),
    (b"\xff\xfe", "malformed JSON"),
    (b"[" * 100_000 + b"]" * 100_000, "malformed JSON"),
])
@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_malformed_body_is_400(server, raw, why):
    status, err = request(server, "api/simulate", raw=raw)
    assert status == 400 and why in err["error"]


@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_only_json_bodies_and_loopback_hosts(server, paper):
    body = json.dumps({"scenario": paper.to_dict()}).encode()
    req = urllib.request.Request(server.url + "api/simulate", data=body, headers={"content-type": "text/plain"})
    with pytest.raises(urllib.error.HTTPError) as exc:
        urllib.request.urlopen(req, timeout=60)
    assert exc.value.code == 415 and "application/json" in json.loads(exc.value.read())["error"]
    # a Host header naming another machine (DNS rebinding) is refused
    req = urllib.request.Request(server.url + "api/scenario", headers={"host": "evil.example:8765"})
    with pytest.raises(urllib.error.HTTPError) as exc:
        urllib.request.urlopen(req, timeout=60)
    assert exc.value.code == 400
    req = urllib.request.Request(server.url.replace("127.0.0.1", "localhost") + "api/scenario")
    with urllib.request.urlopen(req, timeout=60) as r:
        assert r.status == 200


@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_body_over_a_megabyte_is_413(server, paper):
    d = as_json(paper.to_dict())
    d["padding"] = "x" * (MAX_BODY + 10)
    status, err = request(server, "api/simulate", {"scenario": d})
    assert status == 413 and "limit" in err["error"]
    # chunked, with no Content-Length to trust
    import http.client
    host, port = server.url.split("//")[1].rstrip("/").split(":")
    conn = http.client.HTTPConnection(host, int(port), timeout=60)
    conn.putrequest("POST", "/api/simulate")
    conn.putheader("Transfer-Encoding", "chunked")
    conn.putheader("Content-Type", "application/json")
    conn.endheaders()
    chunk = b"x" * 200_000
    try:
        for _ in range(6):
            conn.send(b"%x\r\n%s\r\n" % (len(chunk), chunk))
        conn.send(b"0\r\n\r\n")
    except (BrokenPipeError, ConnectionResetError):
        pass
    resp = conn.getresponse()
    assert resp.status == 413
    conn.close()


@pytest.mark.slow
@pytest.mark.process
def test_a_run_past_the_budget_is_stopped_and_the_server_stays_up(server, paper, monkeypatch):
    monkeypatch.setattr(server.worker, "budget", BUDGET)
    slow = as_json(paper.to_dict())
    # 5e6 fixed RK4 steps: hours (main refuses runs over 1e7 steps as unbounded, before any work)
    slow["simulation"].update(method="rk4", dt=1e-4)
    answer = {}
    thread = threading.Thread(target=lambda: answer.update(r=request(server, "api/simulate", {"scenario": slow})))
    restarts = server.worker.restarts
    thread.start()
    # while it runs, the event loop still answers
    status, sc = request(server, "api/scenario")
    assert status == 200 and sc["arm"]["lengths"]
    thread.join(120)
    status, err = answer["r"]
    assert status == 504
    assert f"budget of {BUDGET:g} s" in err["error"] and "--budget" in err["error"]
    assert server.worker.restarts == restarts + 1
    status, run = request(server, "api/simulate", {"scenario": paper.to_dict()})
    assert status == 200 and run["status"] == "reached"


@pytest.mark.slow
@pytest.mark.process
def test_a_run_nobody_waits_for_is_abandoned(server, paper, monkeypatch):
    """A client that gives up (the page aborts a superseded request) frees the worker: the
    budget is out of the way here, so only the hang-up can stop the run."""
    import time
    monkeypatch.setattr(server.worker, "budget", 1e6)
    slow = as_json(paper.to_dict())
    slow["simulation"].update(method="rk4", dt=1e-4)   # 5e6 RK4 steps: hours (over 1e7 is refused up front)
    restarts = server.worker.restarts
    req = urllib.request.Request(server.url + "api/simulate", data=json.dumps({"scenario": slow}).encode(),
                                 headers={"content-type": "application/json"})
    with pytest.raises(OSError):   # a timeout: the client hangs up
        urllib.request.urlopen(req, timeout=0.5)
    deadline = time.monotonic() + 60.0
    while server.worker.restarts == restarts and time.monotonic() < deadline:
        time.sleep(0.05)
    assert server.worker.restarts == restarts + 1
    status, run = request(server, "api/simulate", {"scenario": paper.to_dict()})
    assert status == 200 and run["status"] == "reached"


@pytest.mark.slow
@pytest.mark.process
def test_a_worker_that_dies_is_replaced(server, paper):
    status, _ = request(server, "api/simulate", {"scenario": paper.to_dict()})
    assert status == 200
    server.worker._proc.kill()          # as the OOM killer would
    server.worker._proc.wait(10)
    status, err = request(server, "api/simulate", {"scenario": paper.to_dict()})
    assert status == 500 and "died" in err["error"]
    status, run = request(server, "api/simulate", {"scenario": paper.to_dict()})
    assert status == 200 and run["status"] == "reached"


@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_toml_and_load_round_trip(server, paper, tmp_path):
    status, out = request(server, "api/toml", {"scenario": paper.to_dict()})
    assert status == 200 and from_dict(tomllib.loads(out["toml"])) == paper
    status, out = request(server, "api/load", {"toml": out["toml"]})
    assert status == 200 and from_dict(out["scenario"]) == paper
    # degrees come back as radians, as the loader reads them
    text = paper.to_toml().replace("[arm]\n", "[arm]\nangle_unit = \"deg\"\n")
    text = re.sub(r"initial_angles = \[.*\]", "initial_angles = [90.0, -150.0, 140.0, -140.0, 140.0, -140.0]", text)
    text = re.sub(r"link1_limit = .*", f"link1_limit = {180 / 7!r}", text)
    text = re.sub(r"joint_max = .*", "joint_max = 160.0", text)
    status, out = request(server, "api/load", {"toml": text})
    assert status == 200
    np.testing.assert_allclose(out["scenario"]["arm"]["initial_angles"], paper.arm.initial_angles, rtol=1e-12)
    status, err = request(server, "api/load", {"toml": "[arm\n"})
    assert status == 422 and err["error"].startswith("malformed TOML")
    # what the file loader refuses is a 422 with its message, not a 500 (deep nesting, huge integers)
    for text, why in (("a = " + "[" * 3000 + "]" * 3000, "nested too deeply"), ("a = [[[[[[[[[[1]]]]]]]]]]", "levels deep"),
                      ("[arm]\nlengths = [1" + "0" * 5000 + "]", "4300")):
        status, err = request(server, "api/load", {"toml": text})
        assert status == 422 and why in err["error"], (status, err)
    status, err = request(server, "api/toml", {"scenario": {"arm": {}}})
    assert status == 422 and "`" in err["error"]


@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_page_is_served(server):
    with urllib.request.urlopen(server.url, timeout=30) as r:
        text = r.read().decode()
    assert r.status == 200 and 'data-testid="time-slider"' in text and '"mode":"viewer"' in text


# -- the form schema --------------------------------------------------------------------------

@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_schema_lists_the_loaders_keys(server):
    status, sch = request(server, "api/schema")
    assert status == 200
    from armnav.scenario import parser as P, schema as S
    for table in ("arm", "control", "simulation"):
        keys = {f["key"] for f in sch["tables"][table]}
        assert keys == (P._REQUIRED[table] | P._OPTIONAL[table]) - {"angle_unit"}
    control = {f["key"]: f for f in sch["tables"]["control"]}
    assert control["switching"]["kind"] == "choice" and control["switching"]["choices"] == list(S.SWITCHING_RULES)
    assert control["gain"]["kind"] == "number-or-list" and control["gain"]["required"]
    assert control["max_joint_speed"] == {"key": "max_joint_speed", "kind": "number-or-list", "required": False,
                                          "default": None}
    sim = {f["key"]: f for f in sch["tables"]["simulation"]}
    assert sim["stop_on_stall"]["kind"] == "bool" and sim["method"]["choices"] == list(S.METHODS)
    # a moving obstacle's velocity or path too (MATH.md section 11): the form is the loader's keys
    assert {f["key"] for f in sch["items"]["obstacles"]} == {"center", "radius", "beta", "safety", "velocity", "path"}
    assert {f["key"] for f in sch["arms"]["arm"]} >= {"base", "lengths", "initial_angles", "link_radius", "gain"}
    assert "arm_beta" in {f["key"] for f in sch["arms"]["control"]}


def test_a_new_control_key_appears_in_the_form_by_itself(monkeypatch):
    """What adding `[control] attractor = "target" | "landmark"` to the scenario's schema and parser does to the form."""
    from armnav.scenario import parser as P, schema as S

    @dataclass(frozen=True)
    class Control(S.Control):
        attractor: str = "target"

    monkeypatch.setitem(form.TABLES, "control", (Control, "control"))
    monkeypatch.setitem(P._OPTIONAL, "control", P._OPTIONAL["control"] | {"attractor"})
    monkeypatch.setattr(S, "ATTRACTORS", ("target", "landmark"), raising=False)
    spec = {f["key"]: f for f in form.schema()["tables"]["control"]}["attractor"]
    assert spec == {"key": "attractor", "kind": "choice", "required": False, "default": "target",
                    "choices": ["target", "landmark"]}


# -- payload details ------------------------------------------------------------------------

def test_json_has_no_nan():
    assert json.loads(to_json({"a": [1.0, float("nan")], "b": {"c": float("inf")}})) == {"a": [1.0, None],
                                                                                        "b": {"c": None}}


def test_payload_of_a_stalled_run_with_an_obstacle():
    sc = armnav.load_scenario(os.path.join(os.path.dirname(__file__), "..", "examples", "obstacle.toml"))
    res = armnav.simulate(sc, t_final=0.2)
    run = run_payload(res)
    assert run["clearance"] is not None and len(run["clearance"]) == run["frames"]
    assert min(c for c in run["clearance"] if c is not None) > 0
    assert run["scenario"]["obstacles"] == as_json(sc.to_dict())["obstacles"]
    assert all(math.isfinite(v) for v in run["lyapunov"])


# -- report.html ----------------------------------------------------------------------------

def test_report_is_self_contained(paper_reach, tmp_path):
    path = write_report(paper_reach, tmp_path / "report.html")
    text = path.read_text()
    assert text == report_html(paper_reach)
    # nothing to fetch: no external script, style, image, font or link
    assert not re.search(r"""(src|href)\s*=\s*["'](?!data:)""", text)
    assert set(re.findall(r"https?://[^\s\"']*", text)) == {"http://www.w3.org/2000/svg"}   # a name, not a fetch
    assert "@import" not in text and "fetch(" in text   # the viewer's fetches exist, but a report makes none
    assert text.count("<script") == 2 and '"mode":"report"' in text
    assert len(text.encode()) < 200_000
    boot = re.search(r'<script type="application/json" id="armnav-boot">(.*?)</script>', text, re.S).group(1)
    run = json.loads(boot)["run"]
    assert run["status"] == "reached" and run["frames"] == 400


def test_docs_say_the_reports_size(paper_reach):
    from pathlib import Path
    page = (Path(__file__).resolve().parents[1] / "docs" / "viewer.md").read_text()   # the README's section moved here
    said = int(re.search(r"On the paper's example it is (\d+) KB", page).group(1))
    assert abs(len(report_html(paper_reach).encode()) / 1000 - said) <= 0.1 * said


def test_report_escapes_script_endings(paper_reach):
    hostile = armnav.paper_example()
    res = armnav.simulate(hostile, t_final=1.0)
    res.message = "</script><script>alert(1)</script> __SCRIPT__"
    text = report_html(res)
    assert text.count("</script>") == 2 and text.count("<script") == 2


def test_run_html_writes_the_report(tmp_path, capsys):
    from armnav.cli.commands import main
    out = tmp_path / "out"
    assert main(["run", "--no-plots", "--html", "--out", str(out)]) == 0
    assert "report.html" in capsys.readouterr().out
    text = (out / "report.html").read_text()
    assert '"mode":"report"' in text and '"status":"reached"' in text
    # the folder's ownership covers it: in the manifest, and a later run without --html removes it
    assert "report.html" in json.loads((out / ".armnav-outputs.json").read_text())["owners"]["run"]
    assert not list(out.glob(".armnav-stage-*"))
    assert main(["run", "--no-plots", "--out", str(out)]) == 0
    assert not (out / "report.html").exists()


# -- armnav view ----------------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.process
def test_armnav_view_prints_the_url_first_and_stops_cleanly_on_ctrl_c():
    proc = subprocess.Popen([sys.executable, "-m", "armnav", "view", "--no-browser", "--port", "0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline().strip()
        assert re.fullmatch(r"http://127\.0\.0\.1:\d+/", first), first
        with urllib.request.urlopen(first + "api/scenario", timeout=60) as r:
            sc = json.loads(r.read())
        assert sc["target"]["center"] == [4.0, 28.5]
        # Ctrl-C with an hours-long run in flight: it ends at once, not at its budget
        sc["simulation"].update(method="rk4", dt=1e-4)   # 5e6 RK4 steps: hours (over 1e7 is refused up front)
        answer = {}

        def slow():
            try:
                answer["r"] = request(type("S", (), {"url": first}), "api/simulate", {"scenario": sc})
            except OSError as exc:   # Ctrl-C came before the request got in
                answer["r"] = exc
        thread = threading.Thread(target=slow)
        thread.start()
        import time
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        thread.join(30)
    finally:
        proc.kill()
    assert proc.returncode == 0
    assert "Traceback" not in err and "ERROR" not in err and "viewer stopped" in err
    r = answer["r"]
    assert isinstance(r, OSError) or (r[0] == 503 and "stopping" in r[1]["error"])
    assert "warning" not in err      # 127.0.0.1: nothing to warn about


def test_listening_beyond_this_machine_says_so():
    assert exposure_note("127.0.0.1") is None and exposure_note("::1") is None
    assert "0.0.0.0" in exposure_note("0.0.0.0") and "not only" in exposure_note("0.0.0.0")
    assert exposure_note("192.168.1.7") is not None


def test_armnav_view_bad_options_are_input_errors(capsys):
    import socket
    from armnav.cli.commands import main
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        assert main(["view", "--no-browser", "--port", str(port)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"armnav: error: `--port` {port}") and len(err.strip().splitlines()) == 1
    assert main(["view", "--no-browser", "--budget", "0"]) == 2
    assert "`--budget`" in capsys.readouterr().err
    assert main(["view", "--no-browser", "--port", "70000"]) == 2
    assert "`--port`" in capsys.readouterr().err


def test_the_warm_up_compiles_everything_a_response_needs():
    """After the worker's warm-up, answering runs (the speed limit, the landmark attractor,
    obstacles) compiles nothing more: a first request's budget never pays for a compile."""
    import sys
    from dataclasses import replace

    import numba

    from armnav.viewer import worker

    def signatures():
        out = {}
        for name, mod in list(sys.modules.items()):
            if name.startswith("armnav"):
                for k, v in vars(mod).items():
                    if isinstance(v, numba.core.registry.CPUDispatcher):
                        out[f"{name}.{k}"] = len(v.signatures)
        return out
    worker._warm_up()
    before = signatures()
    sc = armnav.paper_example(t_final=3.0)
    for s in (sc, sc.replace(control=replace(sc.control, attractor="landmark", max_joint_speed=0.7)),
              sc.replace(obstacles=(armnav.Obstacle(center=(22.0, 4.0), radius=0.7, safety=0.1),)),
              sc.replace(obstacles=(armnav.Obstacle(center=(22.0, 4.0), radius=0.7),),
                         control=replace(sc.control, max_joint_speed=(0.5,) * 6, gain=(0.05,) * 6))):
        assert worker.handle({"kind": "simulate", "scenario": s.to_dict(), "frames": 50})[0] == 200
    after = signatures()
    assert {k: (before.get(k), v) for k, v in after.items() if before.get(k) != v} == {}


@pytest.mark.slow
@pytest.mark.process   # the worker: a fresh Python
def test_the_budget_counts_the_run_not_the_compile():
    """A first request with obstacles, under a budget of 1 s: its run takes milliseconds, the
    compiles (or cache loads) of the clearances and L_p over the frames take longer, and are
    the warm-up's or the worker's preparation's, never the budget's."""
    import asyncio

    from armnav.viewer import worker as w
    wk = w.Worker(budget=1.0)
    try:
        sc = armnav.paper_example(t_final=0.5)
        sc = sc.replace(obstacles=(armnav.Obstacle(center=(22.0, 4.0), radius=0.7),))
        code, body = asyncio.run(wk.run({"kind": "simulate", "scenario": sc.to_dict(), "frames": 10}))
        assert code == 200, body
    finally:
        wk.stop()


@pytest.mark.slow   # two moments of runs, the geometric terms' kernel loaded
def test_the_worker_prepares_the_geometric_terms_apart_from_the_disks(monkeypatch):
    """A polygon, a wall, the workspace box, self-collision or joint ranges (MATH.md section 12)
    take compiled code of their own (the geometric terms' kernel): the worker compiles it over a
    moment before the budgeted run even when a scenario with disks was prepared already (a 10 s
    budget stopped the first polygon's run while its kernel compiled)."""
    from dataclasses import replace

    from armnav.viewer import worker as w
    monkeypatch.setattr(w, "_PREPARED", set())
    sc = armnav.paper_example(t_final=0.5)
    disk = sc.replace(obstacles=(armnav.Obstacle(center=(22.0, 4.0), radius=0.7),))
    worlds = [sc.replace(polygons=(armnav.Polygon([(-4.0, 18.0), (-1.0, 18.0), (-1.0, 21.0)]),)),
              sc.replace(walls=(armnav.Wall([(-30.0, 0.0), (-25.0, 10.0)]),)),
              sc.replace(workspace=armnav.Workspace([[-40.0, 40.0], [-10.0, 45.0]])),
              sc.replace(arm=replace(sc.arm, self_collision=True))]
    keys = {w._paths(as_json(s.to_dict())) for s in [disk, *worlds]}
    assert len(keys) == 5
    w._prepare({"kind": "simulate", "scenario": as_json(disk.to_dict())})
    assert len(w._PREPARED) == 1
    w._prepare({"kind": "simulate", "scenario": as_json(worlds[0].to_dict())})
    assert len(w._PREPARED) == 2             # prepared (answered over a moment), not taken for the disk's


# -- hostile requests and the server's own edges ----------------------------------------------

@pytest.mark.parametrize("depth", [20, 480, 985])
@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_a_deeply_nested_body_is_a_422_not_a_500(server, depth):
    deep = "[" * depth + "1" + "]" * depth
    raw = ('{"scenario": {"arm": {"base": ' + deep + '}}}').encode()
    for path in ("api/simulate", "api/toml"):
        status, err = request(server, path, raw=raw)
        # the loader's verdict (422), or JSON's own limit (400): never a 500
        assert (status, "levels deep") == (422, "levels deep") and "levels deep" in err["error"] or \
            (status == 400 and "recursion" in err["error"]), (status, err)
    assert request(server, "api/toml", {"scenario": armnav.paper_example().to_dict()})[0] == 200


class _Records(list):
    """The records a logger emits (a handler on it: uvicorn's loggers do not propagate to the
    root, and their stream handler holds the sys.stderr of when the server started, which a
    module-scoped server's is not this test's capture)."""

    def __init__(self, name):
        import logging
        super().__init__()
        self.logger = logging.getLogger(name)
        self.handler = logging.Handler(logging.DEBUG)
        self.handler.emit = self.append

    def __enter__(self):
        self.logger.addHandler(self.handler)
        return self

    def __exit__(self, *exc):
        self.logger.removeHandler(self.handler)

    def errors(self):
        return [r for r in self if r.levelno >= 40 or r.exc_info]


@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_a_client_gone_halfway_through_its_body_logs_no_traceback(server):
    import socket
    host, port = server.url.split("//")[1].rstrip("/").split(":")
    body = json.dumps({"scenario": armnav.paper_example().to_dict(), "frames": 2000}).encode()
    with _Records("uvicorn.error") as records:
        # gone halfway through its body
        s = socket.create_connection((host, int(port)))
        s.sendall(b"POST /api/simulate HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                  b"Content-Length: 1000\r\n\r\n{\"scenario\": ")
        s.close()
        # gone while its run is under way, before the answer
        s = socket.create_connection((host, int(port)))
        s.sendall(b"POST /api/simulate HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                  b"Content-Length: %d\r\n\r\n" % len(body) + body)
        time.sleep(0.05)
        s.close()
        assert request(server, "api/toml", {"scenario": armnav.paper_example().to_dict()})[0] == 200
        for _ in range(20):   # the server handles the closed connections within milliseconds
            if records.errors():
                break
            time.sleep(0.05)
    assert not records.errors(), [r.getMessage() for r in records.errors()]


def test_a_client_gone_halfway_through_its_body_is_answered_not_raised():
    """The ASGI app itself, driven by hand: the body's first bytes, then the client's
    disconnect. An exception out of the app is what uvicorn logs as a full traceback."""
    import asyncio

    from armnav.viewer.server import create_app
    app = create_app()
    sent = []
    incoming = [{"type": "http.request", "body": b'{"scenario": ', "more_body": True},
                {"type": "http.disconnect"}]

    async def receive():
        return incoming.pop(0) if incoming else {"type": "http.disconnect"}

    async def send(message):
        sent.append(message)
    scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": "POST",
             "scheme": "http", "path": "/api/simulate", "raw_path": b"/api/simulate", "query_string": b"",
             "root_path": "", "headers": [(b"host", b"127.0.0.1"), (b"content-type", b"application/json"),
                                          (b"content-length", b"1000")],
             "client": ("127.0.0.1", 1), "server": ("127.0.0.1", 80)}
    asyncio.run(app(scope, receive, send))   # no exception
    start = [m for m in sent if m["type"] == "http.response.start"]
    assert start and start[0]["status"] == 499


def test_running_with_a_wrong_scenario_is_a_type_error_before_binding():
    with pytest.raises(TypeError, match="must be an armnav.Scenario"):
        Running("x")


@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_a_loopback_host_other_than_127_0_0_1_answers_its_own_url():
    with Running(host="127.0.0.2") as srv:
        assert srv.url.startswith("http://127.0.0.2:")
        assert request(srv, "api/scenario")[0] == 200


def test_a_host_that_is_not_this_machines_is_blamed_not_the_port():
    from armnav.viewer.server import bind
    with pytest.raises(armnav.ScenarioError, match=r"`--host` '8.8.8.8' is not an address of this machine"):
        bind("8.8.8.8", 0)


@pytest.mark.slow
@pytest.mark.process
@pytest.mark.parametrize("sig, code", [("SIGTERM", 143), ("SIGHUP", 129), ("SIGINT", 0)])
def test_view_exits_with_the_documented_code_on_each_signal(sig, code):
    from pathlib import Path
    env = {**os.environ, "PYTHONPATH": str(Path(armnav.__file__).parents[1])}
    p = subprocess.Popen([sys.executable, "-m", "armnav", "view", "--port", "0", "--no-browser"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        url = p.stdout.readline().strip()
        assert url.startswith("http://127.0.0.1:")
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:     # until it answers
            try:
                urllib.request.urlopen(url, timeout=5).read()
                break
            except OSError:
                time.sleep(0.2)
        p.send_signal(getattr(signal, sig))
        assert p.wait(60) == code
        err = p.stderr.read()
        assert "Traceback" not in err, err
    finally:
        if p.poll() is None:
            p.kill()


@pytest.mark.slow
def test_the_payload_carries_the_runs_own_minimum_clearance():
    sc = armnav.paper_example(t_final=120.0)
    sc = sc.replace(obstacles=(armnav.Obstacle(center=(22.0, 4.0), radius=0.7),))
    res = armnav.simulate(sc)
    run = run_payload(res, frames=20)        # few frames: the closest pass falls between them
    low = run["clearance_min"]
    assert low["value"] == res.min_clearance <= min(run["clearance"])
    assert res.t[0] <= low["t"] <= res.t[-1] and 0 <= low["u"] <= 1
    assert run_payload(armnav.simulate(armnav.paper_example(t_final=1.0)))["clearance_min"] is None


# -- adding an arm (armnav.viewer.add_arm) -------------------------------------------------------

@pytest.mark.slow   # the server starts its worker, a fresh Python
@pytest.mark.process
def test_add_arm_turns_one_arm_into_two_that_load_back(server, paper):
    from armnav.scenario.arms import ArmsScenario
    from armnav.viewer.add_arm import start_gap
    status, out = request(server, "api/add-arm", {"scenario": paper.to_dict()})
    assert status == 200, out
    data = out["scenario"]
    assert "arm" not in data and "landmarks" not in data and "gain" not in data["control"]
    first, second = data["arms"]
    assert first["gain"] == paper.control.gain and first["base"] == list(paper.arm.base)
    assert [lm["center"] for lm in first["landmarks"]] == [list(lm.center) for lm in paper.landmarks]
    # the copy: the same arm and task, moved as one
    dx, dy = np.subtract(second["base"], first["base"])
    assert math.hypot(dx, dy) >= sum(paper.arm.lengths) - 1e-5   # the first ring: one reach away
    for a, b in zip(first["landmarks"] + [first["target"]], second["landmarks"] + [second["target"]]):
        np.testing.assert_allclose(np.subtract(b["center"], a["center"]), [dx, dy], atol=1e-5)
    assert second["initial_angles"] == first["initial_angles"] and second["gain"] == first["gain"]
    sc = from_dict(tomllib.loads(request(server, "api/toml", {"scenario": data})[1]["toml"]))
    assert isinstance(sc, ArmsScenario) and sc.n_arms == 2
    assert start_gap(sc, 1) >= 0.1 * sum(paper.arm.lengths)      # clear, not just apart
    # one arm of [[arms]] loads; a third arm goes where it is clear of both
    assert from_dict({**data, "arms": data["arms"][:1]}).n_arms == 1
    status, out = request(server, "api/add-arm", {"scenario": data})
    assert status == 200 and from_dict(out["scenario"]).n_arms == 3
    # what the loader refuses is a 422 with its message, as for a run
    status, err = request(server, "api/add-arm", {"scenario": {**data, "arms": []}})
    assert status == 422 and err["error"].startswith("`arms` must be a non-empty array")
    assert request(server, "api/add-arm", {"toml": ""})[0] == 400


def test_add_arm_keeps_clear_of_obstacles_and_says_when_it_cannot(paper, monkeypatch):
    from armnav.viewer import add_arm as arms
    from armnav.viewer.add_arm import add_arm
    examples = os.path.join(os.path.dirname(__file__), "..", "examples")
    data = as_json(from_dict(tomllib.load(open(os.path.join(examples, "two_arms.toml"), "rb"))).to_dict())
    free = add_arm(data)["arms"][2]["base"]
    data["obstacles"] = [{"center": free, "radius": 0.5}]   # where the third arm would go
    out = add_arm(data)
    sc = from_dict(out)                                     # the loader's checks: clear of the obstacle
    assert sc.n_arms == 3 and out["arms"][2]["base"] != free and out["obstacles"][0]["center"] == free
    # nowhere clear: only bases on top of the last arm's are tried
    monkeypatch.setattr(arms, "RINGS", (0.01,))
    with pytest.raises(armnav.ScenarioError, match=r"^`arms`: no place found for another arm .* arms\[1\]'s reach "
                                                   r".*24 tried; the first said: `arms\[.\].initial_angles`: .* overlap"):
        add_arm(data)
    monkeypatch.undo()
    bad = paper.to_dict()
    bad["control"]["gain"] = "abc"
    with pytest.raises(armnav.ScenarioError, match=r"^`control.gain` must be a number"):
        add_arm(bad)


# -- issue 26's geometry: polygons, walls, the workspace box, the links' radius ------------------

def world(sc):
    """The paper's example with a polygon near the arm's way to the target (its safety 0.2), a wall
    and the workspace box, the links 0.3 thick (MATH.md section 12)."""
    from dataclasses import replace
    return sc.replace(arm=replace(sc.arm, link_radius=0.3),
                      polygons=(armnav.Polygon([(-4.0, 18.0), (-1.0, 18.0), (-1.0, 21.0), (-4.0, 21.0)], safety=0.2),),
                      walls=(armnav.Wall([(-30.0, 0.0), (-25.0, 10.0)]),),
                      workspace=armnav.Workspace([[-40.0, 40.0], [-10.0, 45.0]]))


def test_the_schema_has_the_polygon_wall_and_workspace_keys():
    sch = form.schema()
    assert [f["key"] for f in sch["items"]["polygons"]][0] == "polygon"
    assert {f["key"] for f in sch["items"]["polygons"]} == {"polygon", "beta", "safety"}
    assert {f["key"] for f in sch["items"]["walls"]} == {"segment", "beta", "safety"}
    assert {f["key"]: f["required"] for f in sch["tables"]["workspace"]} == {"bounds": True, "beta": False}
    arm = {f["key"]: f for f in sch["tables"]["arm"]}
    assert arm["link_radius"]["default"] == 0.0 and arm["self_collision"]["kind"] == "bool"
    assert arm["angle_limits"]["kind"] == "list" and not arm["link1_limit"]["required"]
    keys = [f["key"] for f in sch["arms"]["arm"]]
    assert len(keys) == len(set(keys)) and {"link_radius", "self_collision", "angle_limits"} <= set(keys)
    disk = {f["key"]: f for f in sch["items"]["obstacles"]}
    assert disk["radius"]["required"] and "default" not in disk["radius"]


@pytest.mark.slow   # the server starts its worker, a fresh Python; the geometric terms' kernel compiles there
@pytest.mark.process
def test_a_polygon_dragged_is_run_again_where_it_was_dropped(server, paper):
    """What the page sends when a polygon is dragged (every vertex moved by the drag): the run of
    the scenario with the polygon there, its JSON carrying the polygons, walls and box to draw."""
    sc = world(paper)
    d = as_json(sc.to_dict())
    status, run = request(server, "api/simulate", {"scenario": d})
    assert status == 200, run
    kinds = [next(k for k in ("center", "polygon", "segment") if k in o) for o in run["scenario"]["obstacles"]]
    assert kinds == ["polygon", "segment"]
    assert run["scenario"]["obstacles"][0]["polygon"] == [list(v) for v in sc.polygons[0].vertices]
    assert run["scenario"]["obstacles"][1]["segment"] == [list(v) for v in sc.walls[0].segment]
    assert run["scenario"]["workspace"]["bounds"] == [[-40.0, 40.0], [-10.0, 45.0]]
    assert run["scenario"]["arm"]["link_radius"] == 0.3
    assert from_dict(run["scenario"]) == sc
    moved = as_json(d)
    moved["obstacles"][0]["polygon"] = [[x + 2.5, y - 1.0] for x, y in d["obstacles"][0]["polygon"]]
    status, again = request(server, "api/simulate", {"scenario": moved})
    assert status == 200, again
    assert again["scenario"]["obstacles"][0]["polygon"] == moved["obstacles"][0]["polygon"]
    # run again, not the old run sent back: armnav.simulate's run of the moved polygon, which differs
    assert again["summary"] == as_json(armnav.simulate(from_dict(moved)).summary())
    assert again["summary"]["final_angles"] != run["summary"]["final_angles"]
    # dropped onto the arm: refused with the loader's message naming the polygon, the old run kept by the page
    onto = as_json(d)
    onto["obstacles"][0]["polygon"] = [[3.0, 3.0], [7.0, 3.0], [7.0, 7.0], [3.0, 7.0]]   # over the base (5, 5)
    status, err = request(server, "api/simulate", {"scenario": onto})
    assert status == 422 and "obstacles[0]" in err["error"], err
