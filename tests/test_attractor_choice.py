"""The attractor as a quantity of sweeps (`--vary attractor`) and a choice of tuning (`[tune] attractor`)."""

import csv
import json

import pytest

import armnav
from armnav.scenario import sampling
from armnav.studies import sweep
from armnav.cli.commands import main
from armnav.support.errors import ScenarioError
from armnav.scenario.sampling import SweepSpec
from armnav.studies.tune import TuneSpec, _Tuning


@pytest.fixture(scope="module")
def short():
    return armnav.paper_example(t_final=1.0, stop_on_stall=True)


def test_vary_attractor_draws_both_and_applies_them(short):
    spec = SweepSpec(samples=12, seed=3, vary=("initial_angles", "attractor"))
    drawn = sampling.draw(short, spec)
    names = [v["attractor"] for v, _ in drawn]
    assert set(names) == {"target", "landmark"}
    assert all(sc.control.attractor == v["attractor"] for v, sc in drawn)
    assert "attractor" in sampling.columns(short, spec.vary)


@pytest.mark.slow
def test_vary_attractor_sweep_files(short, tmp_path):
    spec = SweepSpec(samples=6, seed=4, vary=("attractor", "initial_angles"))
    run = sweep.run_sweep(short, spec, tmp_path, workers=1)
    with open(tmp_path / "sweep.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["attractor"] for r in rows] == [v["attractor"] for v in run.values]
    s = json.loads((tmp_path / "summary.json").read_text())
    by = s["by_attractor"]
    assert sum(v["runs"] for v in by.values()) == 6
    assert sum(v["reached"] for v in by.values()) == s["status_counts"]["reached"]
    assert (tmp_path / "basin.png").stat().st_size > 0 and (tmp_path / "success_rate.png").stat().st_size > 0
    # a row is that scenario's own run
    one = armnav.simulate(sampling.with_values(short, run.values[0]))
    assert rows[0]["status"] == one.status


def test_sweep_attractor_choices_are_checked(short):
    assert set(v["attractor"] for v, _ in sampling.draw(
        short, SweepSpec(samples=5, vary=("attractor",), attractors=["landmark"]))) == {"landmark"}
    with pytest.raises(ScenarioError, match="`sweep.attractors` has unknown attractor 'nope'"):
        SweepSpec(vary=("attractor",), attractors=["nope"])
    with pytest.raises(ScenarioError, match="`sweep.attractors` must be a non-empty list"):
        SweepSpec(vary=("attractor",), attractors="target")


def test_cli_sweep_vary_attractor(tmp_path, capsys):
    code = main(["sweep", "--samples", "4", "--vary", "attractor", "--t-final", "1", "--out", str(tmp_path),
                 "--workers", "1", "--no-plots"])
    assert code == 0
    assert "by_attractor" in json.loads((tmp_path / "summary.json").read_text())


def test_tune_attractor_choice():
    sc = armnav.paper_example(t_final=1.0)
    assert TuneSpec().attractors(sc) == ("target",)
    spec = TuneSpec.from_table({"attractor": ["target", "landmark"], "poses": 1, "eval_poses": 1})
    assert spec.attractors(sc) == ("target", "landmark")
    t = _Tuning(sc, spec)
    assert "attractor" not in t.fixed()
    assert t.study_attrs()["attractors"] == ["target", "landmark"]
    fixed = _Tuning(sc, TuneSpec.from_table({"attractor": "landmark", "poses": 1, "eval_poses": 1}))
    assert fixed.fixed()["attractor"] == "landmark"
    assert fixed.with_params(sc, fixed.fixed()).control.attractor == "landmark"
    with pytest.raises(ScenarioError, match="`tune.attractor` has unknown attractor 'x'"):
        TuneSpec.from_table({"attractor": "x"})


@pytest.mark.slow
def test_tune_chooses_among_attractors(tmp_path):
    pytest.importorskip("optuna")
    from armnav.studies.tune import run_tune
    sc = armnav.paper_example(t_final=1.0)
    spec = TuneSpec.from_table({"attractor": ["target", "landmark"], "trials": 3, "poses": 1, "eval_poses": 1,
                                "seed": 1})
    run = run_tune(sc, spec, tmp_path, workers=1)
    assert run.best_params["attractor"] in ("target", "landmark")
    assert run.best.control.attractor == run.best_params["attractor"]
    assert {t.params["attractor"] for t in run.study.trials} <= {"target", "landmark"}
    assert "attractor" in (tmp_path / "report.md").read_text()
