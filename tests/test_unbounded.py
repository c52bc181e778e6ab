"""Unbounded work: a sweep of 10^9 samples starts at once (variations streamed, same rows
for the same seed as the sampler gave before streaming), and rates or frame counts that
cannot finish are refused with the reason before any work."""

import csv
import json
from importlib import import_module   # armnav.simulate is the function, not its module
from pathlib import Path

import pytest

import armnav
from armnav.scenario import sampling
from armnav.studies import sweep
from armnav.cli.commands import main
from armnav.scenario.sampling import SweepSpec

GOLDEN = json.loads((Path(__file__).parent / "data" / "sweep_draws_v1.json").read_text())


def spec_of(entry):
    return SweepSpec(**{**entry["spec"], "vary": tuple(entry["spec"]["vary"])})


@pytest.mark.parametrize("k", range(len(GOLDEN)))
def test_streamed_draws_are_the_rows_of_before(k):
    """tests/data/sweep_draws_v1.json was written by the sampler that drew everything up front."""
    entry = GOLDEN[k]
    sc = armnav.paper_example(t_final=1.0)
    want = [{c: float(v) for c, v in row.items()} for row in entry["values"]]
    assert [v for v, _ in sampling.iter_draws(sc, spec_of(entry))] == want
    assert [v for v, _ in sampling.draw(sc, spec_of(entry))] == want


def test_the_sweep_csv_holds_the_golden_values(tmp_path):
    entry = GOLDEN[1]
    sc = armnav.paper_example(t_final=0.3, stop_on_stall=True)
    sweep.run_sweep(sc, spec_of(entry), tmp_path, workers=1, chunk_size=4, plots=False)
    with open(tmp_path / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [{c: float(r[c]) for c in entry["values"][0]} for r in rows] == \
        [{c: float(v) for c, v in row.items()} for row in entry["values"]]


def test_a_billion_samples_start_at_once(tmp_path, monkeypatch):
    sc = armnav.paper_example(t_final=0.2, stop_on_stall=True)
    calls = []
    real = sampling._draw_valid
    monkeypatch.setattr(sampling, "_draw_valid", lambda *a: calls.append(1) or real(*a))

    def stop(run, outcome):
        if run >= 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt) as exc:
        sweep.run_sweep(sc, SweepSpec(samples=10**9, seed=2), tmp_path, workers=1, plots=False, on_result=stop)
    assert exc.value.kept == (6, 10**9, tmp_path)
    assert len(calls) <= 50   # drawn as handed out: one chunk (at most 50 runs), not 10^9
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["runs"] == 6 and s["runs_planned"] == 10**9 and s["complete"] is False


@pytest.mark.process
@pytest.mark.slow
def test_process_pool_keeps_a_bounded_number_of_chunks_in_flight(tmp_path, monkeypatch):
    sc = armnav.paper_example(t_final=0.2, stop_on_stall=True)
    calls = []
    real = sampling._draw_valid
    monkeypatch.setattr(sampling, "_draw_valid", lambda *a: calls.append(1) or real(*a))
    seen = []

    def stop(run, outcome):
        seen.append(run)
        if len(seen) >= 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(sc, SweepSpec(samples=10**9, seed=2), tmp_path, workers=2, chunk_size=2,
                        plots=False, on_result=stop)
    assert len(calls) <= 1 + 2 * 2 * 2 + 2   # the window: 2 chunks per worker, of 2, and the one being cut


@pytest.mark.parametrize("argv, needle", [
    (["--trajectory", "T.json", "--rate", "1e9"], "gives 5e+11 trajectory points, more than the limit of 1,000,000"),
    (["--trajectory", "T.json", "--rate", "1e4", "--t-final", "1000"], "gives 1e+07 trajectory points"),
    (["--animate", "--fps", "1e6"], "`--fps` must be <= 100"),
    (["--animate", "--duration", "1e6"], "gives 1.5e+07 frames, more than the limit of 3000"),
    (["--animate", "--fps", "60", "--duration", "100"], "gives 6.06e+03 frames"),
])
def test_rates_and_frame_counts_that_cannot_finish_are_refused(tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.setattr(import_module("armnav.run.driver"), "simulate", lambda *a, **k: 1 / 0)   # no work
    argv = [a.replace("T.json", str(tmp_path / "t.json")) for a in argv]
    assert main(["run", "--out", str(tmp_path / "o")] + argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err
    assert not (tmp_path / "o").exists()


def test_the_export_api_bounds_points_too(paper_reach):
    from armnav.present import export
    with pytest.raises(armnav.ScenarioError, match="trajectory points"):
        export.sample(paper_reach, 1e9)


@pytest.mark.parametrize("argv, needle", [
    (["sweep", "--run-timeout", "inf"], "`--run-timeout` must be between 0 (no limit) and 1e+07"),
    (["sweep", "--chunk-size", "1000000000"], "`chunk_size` must be an integer from 1 to 10000"),
    (["sweep", "--workers", "1000000"], "more worker processes than this machine can run"),
    (["tune", "--poses", "1000000000"], "`tune.poses` must be <= 10000"),
])
def test_sweep_and_tune_sizes_that_cannot_finish_are_refused(tmp_path, capsys, argv, needle):
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err
    assert not (tmp_path / "o").exists()
