"""The command line as a user runs it: outputs, exit codes, one-line errors, nothing written."""

import csv
import json
import subprocess
import sys

import pytest

import armnav
from armnav.cli.commands import main


def short_scenario(tmp_path, **sim):
    sc = armnav.paper_example(**{"t_final": 3.0, **sim})
    p = tmp_path / "s.toml"
    p.write_text(sc.to_toml())
    return p


@pytest.mark.slow
def test_run_writes_summary_csv_and_figures(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["run", str(short_scenario(tmp_path, t_final=120.0)), "--out", str(out)])
    assert code == 0
    s = json.loads((out / "summary.json").read_text())
    for key in ("status", "message", "switch_times", "final_end_effector", "final_angles", "time_to_target",
                "min_margin", "lyapunov_nonincreasing", "n_links", "n_landmarks"):
        assert key in s
    assert s["status"] == "reached" and s["n_links"] == 6 and s["n_landmarks"] == 4
    assert len(s["switch_times"]) == 4 and s["time_to_target"] > 1.2
    rows = list(csv.reader((out / "trajectory.csv").open()))
    assert rows[0] == ["t", "mode", "x", "y"] + [f"phi_{i}" for i in range(1, 7)] + ["L"]
    assert float(rows[-1][0]) == pytest.approx(120.0) and rows[-1][1] == "5"
    for name in ("workspace.png", "angles.png", "lyapunov.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = capsys.readouterr().out
    assert "status:        reached" in text and "switch times:" in text and "min margin:" in text
    # no temporary files left; the manifest lists what this run wrote
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == [".armnav-outputs.json"]
    assert json.loads((out / ".armnav-outputs.json").read_text())["owners"]["run"] == [
        "summary.json", "trajectory.csv", "workspace.png", "angles.png", "lyapunov.png"]


def test_not_reached_exits_1_and_still_writes(tmp_path):
    out = tmp_path / "out"
    code = main(["run", str(short_scenario(tmp_path)), "--switching", "paper", "--out", str(out), "--no-plots"])
    assert code == 1
    assert json.loads((out / "summary.json").read_text())["status"] == "stalled"


def test_invalid_input_one_line_exit_2_nothing_written(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(armnav.paper_example().to_toml().replace("xi = 0.001", "xi = -1.0"))
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == "armnav: error: `control.xi` must be > 0, got -1.0\n"
    assert not out.exists()


def test_rk4_leaving_domain_is_reported_in_one_line(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", "--method", "rk4", "--dt", "0.01", "--out", str(out)]) == 2
    err = [line for line in capsys.readouterr().err.strip().splitlines() if "armnav: compiling" not in line]
    assert len(err) == 1 and "would leave the domain D" in err[0] and "smaller `dt`" in err[0]
    assert not out.exists()


def test_ordering_warning_is_printed(tmp_path, capsys):
    d = armnav.paper_example(t_final=0.2).to_toml()
    d = d.replace("center = [26.0, 10.0]", "center = [TMP]").replace("center = [24.0, 17.0]", "center = [26.0, 10.0]")
    d = d.replace("center = [TMP]", "center = [24.0, 17.0]")
    p = tmp_path / "w.toml"
    p.write_text(d)
    main(["run", str(p), "--out", str(tmp_path / "o"), "--no-plots"])
    assert "armnav: warning: landmarks break Def. 3's ordering" in capsys.readouterr().err


@pytest.mark.slow   # starts Python processes
@pytest.mark.process
def test_module_entry_point_and_help():
    r = subprocess.run([sys.executable, "-m", "armnav", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "run" in r.stdout and "example" in r.stdout
    r = subprocess.run([sys.executable, "-m", "armnav", "run", "--method", "nope"], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


@pytest.mark.slow   # starts three Python processes
@pytest.mark.process
def test_the_command_ends_without_teardown_but_with_what_exit_does():
    """`_leave` (the end of the `armnav` command): the exit code, atexit callbacks and buffered
    output kept; a non-daemon thread still working, or a profiler, gets Python's own exit."""
    script = """
import atexit, sys, threading, time
from armnav.cli.commands import _leave
atexit.register(lambda: print("atexit ran"))
sys.stdout.write("buffered ")
if sys.argv[1] == "thread":
    threading.Thread(target=time.sleep, args=(0.3,)).start()
if sys.argv[1] == "profiled":
    sys.setprofile(lambda *a: None)
_leave(3)
sys.setprofile(None)
print("python's own exit")
sys.exit(4)
"""
    for case, code, out in (("plain", 3, "buffered atexit ran\n"), ("thread", 4, "buffered python's own exit\natexit ran\n"),
                            ("profiled", 4, "buffered python's own exit\natexit ran\n")):
        r = subprocess.run([sys.executable, "-c", script, case], capture_output=True, text=True)
        assert (r.returncode, r.stdout) == (code, out), (case, r)


def test_example_command_round_trips(tmp_path, capsys):
    p = tmp_path / "ex.toml"
    assert main(["example", "--out", str(p)]) == 0
    assert armnav.load_scenario(p) == armnav.paper_example()
    assert capsys.readouterr().out.startswith(f"wrote {p} ")   # not silent
