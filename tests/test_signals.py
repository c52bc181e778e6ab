"""SIGINT and SIGTERM sent to real `armnav sweep` and `armnav tune` processes: every finished
row kept, a summary that matches it, one truthful line on stderr, the right exit code."""

import csv
import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

import armnav

pytestmark = [pytest.mark.skipif(os.name != "posix", reason="POSIX signals"), pytest.mark.process,
              pytest.mark.slow]


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    p = tmp_path_factory.mktemp("sig") / "s.toml"
    p.write_text(armnav.paper_example(t_final=1.0, stop_on_stall=True).to_toml())
    return p


_started = []


@pytest.fixture(autouse=True)
def _no_leftovers():
    yield
    while _started:   # a failed test must not leave its armnav running
        p = _started.pop()
        if p.poll() is None:
            p.kill()
            p.wait()


def start(*args):
    p = subprocess.Popen([sys.executable, "-m", "armnav", *map(str, args)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env={**os.environ, "CI": "1"})
    _started.append(p)
    return p


def staged_rows(out):
    """Rows written so far (the CSV is staged in a hidden folder until the sweep ends)."""
    n = 0
    for stage in out.glob(".armnav-stage-*"):
        try:
            with open(stage / "sweep.csv") as f:
                n = max(n, sum(1 for _ in f) - 1)
        except OSError:
            pass
    return n


def wait_for(pred, proc, seconds=90):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"exited early: {proc.returncode} {proc.stderr.read()}")
        if pred():
            return
        time.sleep(0.05)
    proc.kill()
    pytest.fail("the process never got going")


def check_sweep_kept(out, err, planned):
    with open(out / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    s = json.loads((out / "summary.json").read_text())
    assert [int(r["run"]) for r in rows] == list(range(len(rows)))   # a prefix, in run order
    assert s["runs"] == len(rows) > 0 and s["complete"] is False and s["runs_planned"] == planned
    assert sum(s["status_counts"].values()) == len(rows)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert f"kept the {len(rows)} finished runs of {planned}" in lines[0], (lines, len(rows))
    assert not list(out.glob(".armnav-stage-*")) and not (out / ".armnav.lock").exists()
    return s


@pytest.mark.parametrize("sig, workers, code", [(signal.SIGTERM, 2, 143), (signal.SIGINT, 1, 130)])
def test_one_signal_keeps_every_finished_row(scenario, tmp_path, sig, workers, code):
    out = tmp_path / "out"
    p = start("sweep", scenario, "--samples", 100000, "--workers", workers, "--out", out, "--no-plots")
    wait_for(lambda: staged_rows(out) >= 60, p)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    s = check_sweep_kept(out, err, 100000)
    assert s["stopped_by"] == signal.Signals(sig).name


def test_a_second_ctrl_c_during_the_clean_up_keeps_the_summary(scenario, tmp_path):
    out = tmp_path / "out"
    p = start("sweep", scenario, "--samples", 100000, "--workers", 1, "--out", out)   # with figures: slow clean-up
    wait_for(lambda: staged_rows(out) >= 100, p)
    p.send_signal(signal.SIGINT)
    time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    check_sweep_kept(out, err, 100000)


def completed_trials(db):
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=0.1) as c:
            return c.execute("select count(*) from trials where state = 'COMPLETE'").fetchone()[0]
    except sqlite3.Error:
        return 0


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_tune_keeps_its_trials_without_optunas_traceback(scenario, tmp_path, sig, code):
    out = tmp_path / "tune"
    p = start("tune", scenario, "--trials", 10000, "--poses", 1, "--workers", 1, "--out", out)
    wait_for(lambda: completed_trials(out / "study.db") >= 1, p)
    p.send_signal(sig)
    if sig == signal.SIGINT:   # twice: the second one lands in the clean-up
        time.sleep(0.05)
        p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err and "Trial" not in err, err
    n = int(re.search(r"keeps its (\d+) finished trials", lines[0]).group(1))
    assert n == completed_trials(out / "study.db") >= 1
    assert armnav.load_scenario(out / "best.toml").arm.n == 6
    assert not list(out.glob(".armnav-stage-*")) and not (out / ".armnav.lock").exists()
