"""Sweeps: files in run order, identical for equal seeds on every executor, kept on Ctrl-C."""

import csv
import json
from importlib import import_module   # armnav.simulate is the function, not its module

import pytest

import armnav
from armnav.scenario import sampling
from armnav.studies import sweep
from armnav.cli.commands import main
from armnav.scenario.sampling import SweepSpec

T_FINAL = 1.0   # short runs: the paper's arm is between landmarks 3 and 4 by then


@pytest.fixture(scope="module")
def short():
    return armnav.paper_example(t_final=T_FINAL, stop_on_stall=True)


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_wilson_interval_known_values():
    lo, hi = sweep.wilson_interval(5, 10)
    assert lo == pytest.approx(0.236593, abs=1e-6) and hi == pytest.approx(0.763407, abs=1e-6)
    lo, hi = sweep.wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.277533, abs=1e-6)
    assert sweep.wilson_interval(0, 0) == (0.0, 1.0)


@pytest.fixture(scope="module")
def reference(short, tmp_path_factory):
    """A small sweep in this process: the reference other executors must match byte for byte."""
    out = tmp_path_factory.mktemp("ref")
    spec = SweepSpec(samples=8, seed=11, vary=("initial_angles", "gain"), ranges={"gain": [0.02, 0.1]})
    run = sweep.run_sweep(short, spec, out, workers=1, chunk_size=3)
    return spec, out, run


@pytest.mark.slow
def test_sweep_files(reference, short):
    spec, out, run = reference
    r = rows(out / "sweep.csv")
    assert [int(x["run"]) for x in r] == list(range(8))
    assert list(r[0]) == ["run"] + [f"phi_{i}" for i in range(1, 7)] + ["gain"] + sweep.OUTCOME_COLUMNS
    values = [v for v, _ in sampling.draw(short, spec)]
    assert [float(x["phi_1"]) for x in r] == [v["phi_1"] for v in values]
    assert all(x["status"] in ("reached", "stalled", "timeout") for x in r)
    s = json.loads((out / "summary.json").read_text())
    assert s["complete"] and s["runs"] == 8 and s["runs_planned"] == 8 and s["seed"] == 11
    assert sum(s["status_counts"].values()) == 8
    assert 0 <= s["success_ci95"][0] <= s["success_ci95"][1] <= 1
    assert (out / "success_rate.png").stat().st_size > 0 and (out / "basin.png").stat().st_size > 0
    # a run of the sweep is that scenario's own simulation
    one = armnav.simulate(sampling.apply(short, values[0]))
    assert r[0]["status"] == one.status and float(r[0]["min_margin"]) == one.min_margin


@pytest.mark.process
@pytest.mark.slow
def test_same_seed_same_files_on_local_processes(reference, short, tmp_path):
    spec, out, _ = reference
    sweep.run_sweep(short, spec, tmp_path, workers=2, plots=False)   # other executor, other chunks
    assert (tmp_path / "sweep.csv").read_bytes() == (out / "sweep.csv").read_bytes()
    assert (tmp_path / "summary.json").read_bytes() == (out / "summary.json").read_bytes()


@pytest.mark.process
@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_csv(reference, short, tmp_path):
    pytest.importorskip("distributed")
    spec, out, _ = reference
    sweep.run_sweep(short, spec, tmp_path, scheduler="local", workers=2, chunk_size=2, plots=False)
    assert (tmp_path / "sweep.csv").read_bytes() == (out / "sweep.csv").read_bytes()


@pytest.mark.slow
def test_interrupt_keeps_the_finished_rows(reference, short, tmp_path):
    spec, out, _ = reference
    seen = []

    def stop_after_three(run, outcome):
        seen.append(run)
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(short, spec, tmp_path, workers=1, chunk_size=1, on_result=stop_after_three, plots=False)
    assert rows(tmp_path / "sweep.csv") == rows(out / "sweep.csv")[:3]
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["complete"] is False and s["runs"] == 3 and s["runs_planned"] == 8
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == [".armnav-outputs.json"]  # no temporary


def test_a_run_that_raises_is_recorded_not_fatal(short, tmp_path, second_run_raises):
    second_run_raises("f(a) and f(b) must have different signs")
    run = sweep.run_sweep(short, SweepSpec(samples=3, seed=0), tmp_path, workers=1, plots=False)
    r = rows(tmp_path / "sweep.csv")
    assert [x["status"] == "failed" for x in r] == [False, True, False]
    assert r[1]["error"] == "ValueError: f(a) and f(b) must have different signs"
    assert run.summary["errors"] == 1 and run.summary["status_counts"]["failed"] == 1


def test_a_run_past_its_budget_is_recorded_as_failed(short, monkeypatch):
    import time

    def slow(sc, **kw):
        while True:
            time.sleep(0.01)

    monkeypatch.setattr(import_module("armnav.run.driver"), "simulate", slow)
    monkeypatch.setattr(import_module("armnav.studies.batch"), "simulate", slow)
    [o] = sweep.simulate_chunk([short], timeout=0.2)
    assert o.status == "failed" and o.error.startswith("RunTimeout: the run took longer than 0.2 s")


@pytest.mark.slow
def test_cli_sweep_and_its_errors(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(armnav.paper_example(t_final=T_FINAL).to_toml()
                 + '\n[sweep]\nsamples = 3\nseed = 1\nvary = ["initial_angles", "xi"]\n'
                   '[sweep.ranges]\nxi = [1e-4, 1e-2, "log"]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(p), "--out", str(out), "--workers", "1", "--stop-on-stall"]) == 0
    r = rows(out / "sweep.csv")
    assert len(r) == 3 and "xi" in r[0] and "3 runs" in capsys.readouterr().out
    assert main(["sweep", str(p), "--samples", "2", "--vary", "gain", "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "missing key `sweep.ranges.gain`" in err
    assert not (tmp_path / "bad").exists()
    assert main(["run", str(p), "--no-plots", "--out", str(tmp_path / "run")]) in (0, 1)   # [sweep] ignored


def test_wilson_bounds_are_exact_at_none_and_all():
    for n in (1, 3, 7, 10, 99, 300, 1000, 4321):
        assert sweep.wilson_interval(0, n)[0] == 0.0
        assert sweep.wilson_interval(n, n)[1] == 1.0
        lo, hi = sweep.wilson_interval(1, n)
        assert 0.0 < lo < hi <= 1.0


def test_a_worker_compiles_before_its_first_runs_wall_clock_starts(monkeypatch):
    """A cold numba cache's compile (the composite's kernel: ~80 s of CPU, more on a loaded
    machine) ran inside the first run's max_wall_s: a fresh installation's first sweep of two arms
    had the first run of each worker `failed` (RunTimeout). The warm-up runs before any budget, once
    per process and kind of run."""
    from contextlib import contextmanager
    from armnav.run import driver
    from armnav.scenario.arms import two_arm_example
    events = []
    real = driver.simulate

    def simulate(sc, **kw):
        events.append(("simulate", sc.simulation.t_final))
        return real(sc, **kw)

    @contextmanager
    def budget(timeout):
        events.append(("budget", timeout))
        yield

    monkeypatch.setattr(driver, "simulate", simulate)
    monkeypatch.setattr(sweep, "_budget", budget)
    monkeypatch.setattr(sweep, "_WARM", set())
    sc = two_arm_example(t_final=0.2)
    out = sweep.simulate_chunk([sc, sc], timeout=60.0)
    assert [o.status for o in out] == ["timeout", "timeout"]
    assert events[0] == ("simulate", 1e-9) and events[1] == ("budget", 60.0)
    assert events[2:] == [("simulate", 0.2), ("budget", 60.0), ("simulate", 0.2)]
    sweep.simulate_chunk([sc], timeout=60.0)   # once per process
    assert events[5:] == [("budget", 60.0), ("simulate", 0.2)]


@pytest.mark.parametrize("ranges, named", [
    ({"gain": [1e-3, 1e300, "log"]}, "`sweep.ranges.gain`: at the high end (1e+300)"),
    ({"gain": [1e-3, 1e100], "xi": [1e-3, 1e60]}, "`sweep.ranges.gain` and `sweep.ranges.xi`: at the high end"),
])
def test_a_range_whose_high_end_overflows_is_refused_before_any_run(short, tmp_path, ranges, named):
    """A run there was recorded as `failed` (the scale check's refusal as its error), where the
    same scenario as a file is refused: the range is the input error."""
    spec = SweepSpec(samples=3, vary=tuple(ranges), ranges=ranges)
    with pytest.raises(armnav.ScenarioError) as err:
        sweep.run_sweep(short, spec, tmp_path / "out", workers=1)
    assert named in str(err.value) and "overflows float64" in str(err.value)
    assert not (tmp_path / "out").exists()
