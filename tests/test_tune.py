"""Tuning: a seeded Optuna study over fixed poses, best.toml that `armnav run` takes, resume, Ctrl-C."""

import json

import pytest

import armnav
from armnav.cli.commands import main
from armnav.studies.sweep import Outcome
from armnav.studies.tune import TuneSpec, run_tune, score, start_params

pytest.importorskip("optuna")

T_FINAL = 2.0


def test_score_is_lexicographic():
    ok = Outcome("reached", 90.0, 0.2, 4, 100)
    slow_ok = Outcome("reached", 99.0, 0.2, 4, 100)
    fail = Outcome("stalled", None, 0.2, 2, 100)
    thin = Outcome("reached", 10.0, 0.001, 4, 100)   # reached, but too close to a joint limit
    s = lambda *o: score(list(o), 4, 0.01, 100.0)["objective"]  # noqa: E731
    assert s(ok, ok) < s(slow_ok, slow_ok) < s(ok, fail) < s(fail, fail)
    assert s(ok, thin) == s(ok, fail)
    assert score([ok, fail], 4, 0.01, 100.0)["failed"] == 1


@pytest.mark.parametrize("table, needle", [
    ({"trails": 3}, "unknown key `tune.trails`"),
    ({"poses": 0}, "`tune.poses` must be an integer >= 1, got 0"),
    ({"ranges": {"xi": [0.1, 0.01]}}, "`tune.ranges.xi` must have finite 0 < low < high"),
    ({"ranges": {"gain": -1}}, "`tune.ranges.gain` must be > 0"),
    ({"min_margin": 0.2}, "`tune.min_margin` must be >= 0 and below `tune.angle_inset`"),
])
def test_bad_tune_tables_name_the_key(table, needle):
    with pytest.raises(armnav.ScenarioError) as e:
        TuneSpec.from_table(table)
    assert needle in str(e.value)


def test_unknown_range_name_is_an_error():
    with pytest.raises(armnav.ScenarioError, match="unknown key `tune.ranges.eta_9`"):
        TuneSpec(ranges={"eta_9": [0.1, 1.0]}).space(armnav.paper_example())


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune")
    sc = armnav.paper_example(t_final=T_FINAL)
    spec = TuneSpec(trials=2, poses=2, eval_poses=2, seed=3)
    return sc, spec, out, run_tune(sc, spec, out, workers=1)


@pytest.mark.slow   # tuned: a study
def test_tune_writes_best_toml_and_report(tuned, tmp_path):
    sc, spec, out, run = tuned
    trials = run.study.trials
    assert len(trials) == 2 and trials[0].params == {k: v for k, v in start_params(sc).items()}
    best = armnav.load_scenario(out / "best.toml")
    assert best.arm == sc.arm and best.simulation == sc.simulation
    assert best.control.xi == run.best_params["xi"] and best.target.eta == run.best_params["eta_target"]
    r = json.loads((out / "report.json").read_text())
    for who in ("start", "best"):
        e = r["evaluation"][who]
        assert e["poses"] == 2 and 0 <= e["success_rate"] <= 1 and len(e["success_ci95"]) == 2
    assert "| start |" in (out / "report.md").read_text()
    assert (out / "study.db").exists()
    assert main(["run", str(out / "best.toml"), "--t-final", "0.5", "--no-plots", "--out", str(tmp_path)]) in (0, 1)


@pytest.mark.slow   # tuned: a study, continued
def test_resume_continues_and_a_clash_is_an_error(tuned):
    sc, spec, out, _ = tuned
    storage = f"sqlite:///{out / 'study.db'}"     # named by the user: a clash is an error
    with pytest.raises(armnav.ScenarioError, match="already exists .* add --resume"):
        run_tune(sc, spec, out, workers=1, storage=storage)
    run = run_tune(sc, spec.with_overrides(trials=1, eval_poses=1), out, workers=1, resume=True)
    assert len(run.study.trials) == 3
    with pytest.raises(armnav.ScenarioError, match="made with other settings"):
        run_tune(sc, spec.with_overrides(trials=1, seed=4), out, workers=1, resume=True)


@pytest.mark.slow
def test_a_rerun_into_the_folders_own_study_starts_afresh_and_says_so(tmp_path):
    sc = armnav.paper_example(t_final=T_FINAL)
    spec = TuneSpec(trials=1, poses=1, eval_poses=1, seed=3)
    run_tune(sc, spec, tmp_path, workers=1)
    with pytest.warns(UserWarning, match=r"replaced study 'armnav' \(1 trials\)"):
        run = run_tune(sc, spec, tmp_path, workers=1)
    assert len(run.study.trials) == 1 and (tmp_path / "best.toml").is_file()


@pytest.mark.slow   # a study (and, alone, Optuna's import): 1.5 s of CPU
def test_interrupt_keeps_the_trials_and_writes_best(tmp_path):
    sc = armnav.paper_example(t_final=T_FINAL)

    def stop(study, trial):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_tune(sc, TuneSpec(trials=5, poses=1, eval_poses=1), tmp_path, workers=1, on_trial=stop)
    import optuna
    study = optuna.load_study(study_name="armnav", storage=f"sqlite:///{tmp_path / 'study.db'}")
    assert [t.state for t in study.trials] == [optuna.trial.TrialState.COMPLETE]
    assert armnav.load_scenario(tmp_path / "best.toml").control.xi == pytest.approx(0.001)


@pytest.mark.parametrize("url", ["nosuchdb://x", "not a url", "mysql+nosuchdriver://u@h/db"])
def test_cli_tune_bad_storage_is_one_line_before_any_worker(tmp_path, capsys, url):
    # no worker pool starts for it (the conftest counts the Pythons a test starts)
    code = main(["tune", "--trials", "1", "--storage", url, "--out", str(tmp_path / "o")])
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "`--storage`" in err
    assert not (tmp_path / "o").exists()


# -- several arms (issue 25): every arm's gains its own parameters, written back into its [[arms]] table

def _two_arms(t_final=T_FINAL):
    from armnav.scenario.arms import two_arm_example
    return two_arm_example(t_final=t_final)


def test_every_arm_has_its_own_gain_and_etas_and_shares_xi_and_tau():
    sc = _two_arms()
    space = TuneSpec(ranges={"gain": [0.5, 2.0], "arm2_gain": [1.0, 3.0], "arm1_eta": 0.2}).space(sc)
    assert space == {"xi": (1e-4, 0.1), "tau": (1e-6, 1e-4),
                     "arm1_gain": (0.5, 2.0), "arm1_eta_1": 0.2, "arm1_eta_target": 0.2,
                     "arm2_gain": (1.0, 3.0), "arm2_eta_target": (1e-3, 1.0)}
    assert start_params(sc, space) == {"xi": 0.01, "tau": 1e-4, "arm1_gain": 1.0, "arm1_eta_1": 0.1,
                                       "arm1_eta_target": 0.1, "arm2_gain": 1.0, "arm2_eta_target": 0.1}
    from armnav.scenario.sampling import with_values
    tuned = with_values(sc, {"xi": 0.02, "arm1_gain": 1.5, "arm2_gain": 0.7, "arm2_eta_target": 0.3})
    assert [a.control.gain for a in tuned.arms] == [1.5, 0.7] and {a.control.xi for a in tuned.arms} == {0.02}
    assert tuned.arms[1].target.eta == 0.3 and tuned.arms[0].target.eta == 0.1
    with pytest.raises(armnav.ScenarioError, match="unknown key `tune.ranges.arm3_gain`"):
        TuneSpec(ranges={"arm3_gain": [0.5, 2.0]}).space(sc)
    with pytest.raises(armnav.ScenarioError, match="unknown key `tune.ranges.arm2_eta_1`"):   # arm 2 has no landmark
        TuneSpec(ranges={"arm2_eta_1": [0.5, 2.0]}).space(sc)
    with pytest.raises(armnav.ScenarioError, match="unknown key `tune.ranges.arm3_gain`"):   # as the file loads
        armnav.from_dict({**sc.to_dict(), "tune": {"ranges": {"arm3_gain": [0.5, 2.0]}}})


@pytest.mark.slow   # a study of two arms
def test_tune_of_two_arms_writes_each_arms_gain_into_its_table(tmp_path):
    sc = _two_arms()
    spec = TuneSpec(trials=3, poses=2, eval_poses=1, seed=1, ranges={"gain": [0.5, 4.0]})
    run = run_tune(sc, spec, tmp_path, workers=1)
    p = run.best_params
    assert {"arm1_gain", "arm2_gain", "xi", "tau"} <= set(p)
    best = armnav.load_scenario(tmp_path / "best.toml")
    assert best.n_arms == 2 and "[[arms]]" in (tmp_path / "best.toml").read_text()
    for a in range(2):
        assert best.arms[a].control.gain == p[f"arm{a + 1}_gain"]
        assert best.arms[a].target.eta == p[f"arm{a + 1}_eta_target"]
        assert best.arms[a].arm == sc.arms[a].arm
        assert best.arms[a].control.xi == p["xi"]
    # a trial's gains differ from arm to arm (each is its own parameter)
    assert any(t.params["arm1_gain"] != t.params["arm2_gain"] for t in run.study.trials if "arm1_gain" in t.params)
    assert run.study.trials[0].params == {k: v for k, v in start_params(sc, spec.space(sc)).items()
                                          if isinstance(spec.space(sc)[k], tuple)}


@pytest.mark.slow   # two studies
def test_a_one_arm_arms_file_tunes_as_its_arm_file(tmp_path):
    from armnav.scenario.arms import parse_arms
    sc = armnav.paper_example(t_final=T_FINAL)
    d = sc.to_dict()
    arm = dict(d["arm"], gain=d["control"].pop("gain"), landmarks=d["landmarks"], target=d["target"])
    k1 = parse_arms({"arms": [arm], "control": d["control"], "simulation": d["simulation"]})
    spec = TuneSpec(trials=2, poses=2, eval_poses=1, seed=3)
    one = run_tune(sc, spec, tmp_path / "one", workers=1)
    multi = run_tune(k1, spec, tmp_path / "multi", workers=1)
    assert one.best_params == multi.best_params and one.study.best_value == multi.study.best_value
    best = armnav.load_scenario(tmp_path / "multi" / "best.toml")
    assert best.n_arms == 1 and best.arms[0].control == armnav.load_scenario(tmp_path / "one" / "best.toml").control


def test_a_range_whose_high_end_overflows_is_refused_before_any_trial(tmp_path):
    sc = armnav.paper_example(t_final=T_FINAL)
    spec = TuneSpec(trials=2, poses=1, eval_poses=1, ranges={"gain": [1e-3, 1e300]})
    with pytest.raises(armnav.ScenarioError, match=r"`tune.ranges.gain`: at the high end \(1e\+300\) .*overflows"):
        run_tune(sc, spec, tmp_path / "out", workers=1)
    assert not (tmp_path / "out").exists()
