"""`armnav plan`: automatic escape landmarks (issue #10). Trial counts are capped, never timed."""

import importlib
import json
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

import armnav
from armnav.studies import reachability
from armnav.scenario import sampling
from armnav.support.errors import OrderingWarning, ScenarioError
from armnav.core.kinematics import joint_positions
from armnav.studies.plan import PlanOptions, plan
from armnav.scenario.loading import from_dict
from armnav.scenario.schema import Landmark
from conftest import run_cli

CAP = dict(budget_s=600.0, max_trials=150)   # the trial cap binds, so the test does not depend on speed


def _pose(sc, k, seed=7):
    pose = sampling.random_poses(sc, k + 1, seed, 0.03)[k]
    return sampling.with_values(sc, sampling.pose_values(pose))


@pytest.fixture(scope="module")
def failing():
    """A pose of the paper's example from which the paper's controller does not reach."""
    sc = _pose(armnav.paper_example(), 1)
    assert armnav.simulate(sc).status != "reached"
    return sc


@pytest.fixture(scope="module")
def planned(failing):
    # the paper's attractor: from this pose only automatic landmarks can get it through
    return plan(failing, attractor="target", **CAP)


def test_plan_reaches_where_the_paper_controller_fails(failing, planned):
    p = planned
    assert p.attempts[0].stage == "given" and p.attempts[0].status != "reached"
    assert p.reached, p.reason
    r = p.result
    assert r.status == "reached" and r.proof_ok
    assert r.lyapunov_nonincreasing and r.domain_kept
    # every landmark, the user's among them in their order, visited: one switch per landmark
    assert len(r.switch_times) == len(p.scenario.landmarks)
    assert p.scenario.user_landmarks == failing.landmarks
    assert len(p.auto_landmarks) >= 1 and all(lm.auto for lm in p.auto_landmarks)
    assert len([a for a in p.attempts if a.stage != "final"]) <= CAP["max_trials"]
    # the end effector really entered every disk, in order
    x = r.end_effector
    t = r.t
    for lm, ts in zip(p.scenario.landmarks, r.switch_times):
        k = int(np.searchsorted(t, ts))
        assert np.hypot(*(x[k] - lm.center)) <= lm.radius + 1e-6


def test_plan_may_choose_the_landmark_attractor(failing):
    p = plan(failing, **CAP)
    assert p.reached, p.reason
    assert p.result.proof_ok and len(p.result.switch_times) == len(p.scenario.landmarks)
    assert p.scenario.user_landmarks == failing.landmarks
    assert p.attractor in armnav.studies.plan.attractors()
    assert p.summary()["attractor"] == p.scenario.control.attractor


def test_plan_escapes_a_jam_under_the_landmark_attractor():
    """A pose whose landmark-first run jams against the joint limits short of LM1: only
    automatic landmarks get it through."""
    sc = _pose(armnav.paper_example(), 35, seed=2026)
    alone = armnav.simulate(armnav.studies.plan.with_landmarks(sc, sc.landmarks, "landmark"))
    assert alone.status == "stalled" and len(alone.switch_times) == 0
    p = plan(sc, attractor="landmark", **CAP)
    assert p.reached, p.reason
    assert p.auto_landmarks and p.result.proof_ok and p.scenario.control.attractor == "landmark"


def test_planned_scenario_reruns_to_the_same_result(planned):
    again = armnav.simulate(armnav.from_dict(planned.scenario.to_dict()))
    assert again.switch_times == planned.result.switch_times
    np.testing.assert_array_equal(again.final_end_effector, planned.result.final_end_effector)
    assert again.summary() == planned.result.summary()


def _cli(*args, cwd):
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "armnav", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


@pytest.mark.process
@pytest.mark.slow
def test_cli_plan_then_run_reproduces(tmp_path, failing):
    (tmp_path / "pose.toml").write_text(failing.to_toml())
    p = _cli("plan", "pose.toml", "--out", "plan", "--max-trials", "150", "--budget-s", "600", "--no-plots",
             "--attractor", "target", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    text = (tmp_path / "plan" / "planned.toml").read_text()
    assert "auto = true" in text
    info = json.loads((tmp_path / "plan" / "plan.json").read_text())
    assert info["reached"] is True and info["auto_landmarks"] and info["attempts"][0]["stage"] == "given"
    assert all(a["why"] for a in info["attempts"])
    r = _cli("run", "plan/planned.toml", "--out", "run", "--no-plots", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    a = json.loads((tmp_path / "plan" / "summary.json").read_text())
    b = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert a == b


def test_budget_zero_runs_the_scenario_as_given_only(failing, paper_reach):
    p = plan(failing, budget_s=0)
    assert not p.reached
    # the scenario as given runs to its end, as `armnav run` runs it; nothing else: no search,
    # no final run, and no budget ran out (there was none to run out)
    assert [a.stage for a in p.attempts] == ["given"]
    assert "as given only" in p.reason and "no plan" in p.reason
    assert p.out_of_budget is None
    assert p.result.status == p.attempts[0].status == "stalled"
    assert p.auto_landmarks == []
    # the paper's example reaches as given (issue 27: it was cut at t = 0.32 by a 1e-6 s budget)
    q = plan(armnav.paper_example(), budget_s=0)
    assert q.reached and q.out_of_budget is None and [a.stage for a in q.attempts] == ["given"]
    assert q.result.status == "reached"
    assert q.result.time_to_target == paper_reach.time_to_target
    assert q.scenario == armnav.paper_example()


@pytest.mark.slow
@pytest.mark.process
def test_cli_budget_zero_exit_1(tmp_path, failing):
    (tmp_path / "pose.toml").write_text(failing.to_toml())
    p = _cli("plan", "pose.toml", "--out", "o", "--budget-s", "0", "--no-plots", cwd=tmp_path)
    assert p.returncode == 1, p.stderr
    info = json.loads((tmp_path / "o" / "plan.json").read_text())
    assert info["reached"] is False and "`budget_s` = 0" in info["reason"]
    assert "NO plan found" in (tmp_path / "o" / "planned.toml").read_text()
    # written as `armnav run` writes: the folder's manifest lists them, no staging left behind
    manifest = json.loads((tmp_path / "o" / ".armnav-outputs.json").read_text())
    assert list(manifest["owners"]) == ["plan"]
    assert set(manifest["owners"]["plan"]) == {"planned.toml", "plan.json", "summary.json", "trajectory.csv"}
    assert not list((tmp_path / "o").glob(".armnav-stage-*"))


@pytest.mark.slow
@pytest.mark.process
def test_unreachable_landmark_is_an_input_error(tmp_path):
    sc = armnav.paper_example()
    # 20 below the base: within the arm's length, but joint 1 keeps link 1 above theta
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OrderingWarning)
        bad = sc.replace(landmarks=sc.landmarks[:2] + (Landmark((5.0, -15.0), 0.5, 0.05),) + sc.landmarks[2:])
    with pytest.raises(ScenarioError, match=r"`LM3`.*cannot be reached within the joint limits"):
        plan(bad, budget_s=5)
    (tmp_path / "bad.toml").write_text(bad.to_toml())
    for command in ("plan", "run"):   # `armnav run` refuses it too, before the run
        p = _cli(command, "bad.toml", "--out", "o", cwd=tmp_path)
        assert p.returncode == 2
        errors = [line for line in p.stderr.splitlines() if line.startswith("armnav: error:")]
        assert len(errors) == 1 and "`LM3`" in errors[0] and "joint limits" in errors[0]
        assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("options, name", [
    ({"budget_s": -1.0}, "budget_s"), ({"budget_s": float("nan")}, "budget_s"),
    ({"max_landmarks": -1}, "max_landmarks"), ({"attractor": "nope"}, "attractor"),
    ({"max_trials": -3}, "max_trials"), ({"candidates": 0}, "candidates"), ({"workers": 0}, "workers"),
    ({"workers": 10**6}, "workers"), ({"seed": True}, "seed"),
])
def test_bad_options_are_one_line_errors(options, name):
    with pytest.raises(ScenarioError, match=f"`{name}`"):
        PlanOptions(**options)
    with pytest.raises(ScenarioError, match=f"`{name}`"):
        plan(armnav.paper_example(), **options)


def test_unknown_option_is_an_error():
    with pytest.raises(TypeError):
        plan(armnav.paper_example(), budget=3)


@pytest.mark.parametrize("args, flag", [(["--budget-s", "-1"], "--budget-s"), (["--attractor", "nope"], "--attractor"),
                                        (["--max-landmarks", "-2"], "--max-landmarks")])
def test_cli_bad_options_exit_2_before_any_work(tmp_path, capsys, monkeypatch, args, flag):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(["plan", "--out", "o", *args], capsys)
    assert code == 2
    assert err.count("\n") == 1 and flag in err
    assert not (tmp_path / "o").exists()


def test_cli_out_that_is_a_file_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    (tmp_path / "f").write_text("x")
    monkeypatch.chdir(tmp_path)
    code, out, err = run_cli(["plan", "--out", "f"], capsys)
    assert code == 2 and "`--out`" in err and "plan:" not in out
    assert (tmp_path / "f").read_text() == "x"


def test_paper_rule_is_refused():
    sc = armnav.paper_example()
    from dataclasses import replace
    with pytest.raises(ScenarioError, match="`control.switching`"):
        plan(sc.replace(control=replace(sc.control, switching="paper")))


@pytest.mark.process
def test_workers_give_the_same_plan(failing):
    """A round of candidates on two processes: the same attempts as on one."""
    one = plan(failing, attractor="target", budget_s=600, max_trials=40)
    two = plan(failing, attractor="target", budget_s=600, max_trials=40, workers=2)
    assert [a.as_dict() for a in one.attempts] == [a.as_dict() for a in two.attempts]
    assert one.scenario == two.scenario


def test_max_landmarks_zero_adds_none(failing):
    p = plan(failing, budget_s=600, max_trials=10, max_landmarks=0)
    assert p.auto_landmarks == []


def test_already_reaching_scenario_is_kept_as_is():
    sc = armnav.paper_example()
    p = plan(sc, budget_s=600, max_trials=5)
    assert p.reached and p.scenario == sc and p.auto_landmarks == []


def test_figures_tell_auto_landmarks_apart(planned):
    fig = planned.result.plot_workspace()
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert "a1" in texts and "LM1" in texts and "LM4" in texts
    assert "automatic landmark" in " ".join(fig.axes[0].get_title().split())   # the title may wrap
    import matplotlib.pyplot as plt
    plt.close(fig)


def test_animation_labels_follow_the_figures():
    from armnav.present.animation import landmark_label
    sc = armnav.paper_example()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OrderingWarning)
        sc2 = sc.replace(landmarks=(Landmark((20.0, 8.0), 0.5, 0.05, auto=True),) + sc.landmarks[:2]
                         + (Landmark((20.0, 20.0), 0.5, 0.05, auto=True),) + sc.landmarks[2:])
    assert [landmark_label(sc2, p) for p in range(1, 7)] == ["a1", "LM1", "LM2", "a2", "LM3", "LM4"]


def test_messages_name_landmarks_as_the_figures_do():
    """An automatic landmark around the start is passed at t = 0, so mode 2 heads for the user's
    LM1: the message names LM1, not "landmark 2"."""
    from dataclasses import replace
    sc = armnav.paper_example()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OrderingWarning)
        sc2 = sc.replace(landmarks=(Landmark(sc.start_point(), 0.5, 0.05, auto=True),) + sc.landmarks,
                         simulation=replace(sc.simulation, t_final=0.05))
    r = armnav.simulate(sc2)
    assert r.status == "timeout" and "mode 2" in r.message, r.message
    assert "landmark LM1 at" in r.message and "entering landmark LM1" in r.message, r.message
    assert "landmark 2" not in r.message
    sc3 = sc2.replace(landmarks=sc2.landmarks[:1] + (Landmark(sc.landmarks[0].center, 0.5, 0.05, auto=True),)
                      + sc.landmarks[1:])
    r3 = armnav.simulate(sc3)
    assert "landmark a2 at" in r3.message, r3.message


# -- the `auto` key -------------------------------------------------------------------------

def test_auto_key_round_trips():
    sc = armnav.paper_example()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OrderingWarning)
        sc2 = sc.replace(landmarks=(Landmark((20.0, 8.0), 0.5, 0.05, auto=True),) + sc.landmarks)
        back = from_dict(__import__("tomllib").loads(sc2.to_toml()))
    assert back == sc2 and back.landmarks[0].auto and not back.landmarks[1].auto
    assert back.user_landmarks == sc.landmarks
    assert "auto = " not in sc.to_toml()   # files without automatic landmarks do not change


def test_auto_key_is_checked():
    d = armnav.paper_example().to_dict()
    d["landmarks"][0]["auto"] = "yes"
    with pytest.raises(ScenarioError, match=r"`LM1.auto` must be true or false"):
        from_dict(d)
    d = armnav.paper_example().to_dict()
    d["target"]["auto"] = True
    with pytest.raises(ScenarioError, match="unknown key `target.auto`"):
        from_dict(d)


# -- reachability within the joint limits -----------------------------------------------------

def test_witness_poses_reach_the_paper_landmarks():
    sc = armnav.paper_example()
    base, lengths = np.array(sc.arm.base), np.array(sc.arm.lengths)
    box = reachability.joint_box(sc)
    for lm in list(sc.landmarks) + [sc.target]:
        phi = reachability.witness(sc, lm.center, lm.radius)
        assert phi is not None
        assert np.all(phi > box[:, 0]) and np.all(phi < box[:, 1])
        assert np.hypot(*(joint_positions(base, lengths, phi)[-1] - lm.center)) < lm.radius


def test_proof_of_unreachability():
    sc = armnav.paper_example()
    assert reachability.prove_unreachable(sc, (5.0, -15.0), 0.5) is True
    assert reachability.prove_unreachable(sc, (26.0, 10.0), 0.5) is False
    r = reachability.classify(sc, (5.0, -15.0), 0.5, "landmarks[0]")
    assert r.verdict == "unreachable" and "landmarks[0]" in r.sentence()


def test_bound_never_exceeds_the_true_distance():
    """The branch and bound's lower bound over a box, against sampled poses of that box."""
    sc = armnav.paper_example()
    lengths, base = np.array(sc.arm.lengths), np.array(sc.arm.base)
    rng = np.random.default_rng(3)
    box = reachability.joint_box(sc)
    for w in (0.0, 0.05, 0.4, 1.5):
        for _ in range(40):
            phi = rng.uniform(box[:, 0], box[:, 1])
            b = np.stack([phi - w, phi + w], axis=1)[None]
            c = rng.uniform(-20, 30, 2)
            bound = reachability._bound_gap(b, sc.arm.chain, c - base)[0]
            samples = rng.uniform(b[0, :, 0], b[0, :, 1], (3000, len(phi)))
            samples[0] = phi
            true = np.min(np.hypot(*(joint_positions(base, lengths, samples)[:, -1] - c).T))
            assert bound <= true + 1e-9
            if w == 0.0:
                assert bound == pytest.approx(true, abs=1e-9)


def test_one_trial_is_singular(paper):
    report = plan(paper, budget_s=0).report()   # the scenario as given: one trial
    assert "(1 trial in " in report and "(1 trial)" in report and "1 trials" not in report


# -- the budget bounds everything plan does; input errors come before the work; options hold --

def test_the_budget_covers_the_reachability_proof(monkeypatch):
    """A target near the workspace's edge: finding it reachable takes a long proof, which a
    budget of 0 leaves out (only the short proof that `armnav run` makes too)."""
    import math
    from armnav.studies import reachability
    sc = armnav.paper_example(t_final=1.0)
    c = (5 + 25.19 * math.cos(1.2), 5 + 25.19 * math.sin(1.2))
    sc = sc.replace(landmarks=(), target=armnav.Landmark(c, 0.001, 0.06, name="target"))
    calls = []
    for name in ("prove_unreachable", "witness"):
        def counting(*a, _real=getattr(reachability, name), _name=name, **k):
            calls.append((_name, k.get("max_boxes"), k.get("starts")))
            return _real(*a, **k)
        monkeypatch.setattr(reachability, name, counting)
    armnav.plan(sc, budget_s=0)
    # the cheap witness and the short proof only: no long proof, no polished witness search
    assert calls and all((boxes or 0) <= 5_000 and starts is None for _, boxes, starts in calls), calls


def test_a_scenario_run_refuses_is_refused_before_the_search(tmp_path, monkeypatch, capsys):
    import sys
    from armnav.cli.commands import main
    simulate_module = importlib.import_module("armnav.run.driver")   # also when run alone
    sc = armnav.paper_example(t_final=50.0)
    sc = sc.replace(simulation=armnav.Simulation(t_final=50.0, method="rk4", dt=0.01))
    (tmp_path / "rk4.toml").write_text(sc.to_toml())
    runs = []
    real = simulate_module.simulate
    monkeypatch.setattr(simulate_module, "simulate", lambda *a, **k: runs.append(1) or real(*a, **k))
    assert main(["plan", str(tmp_path / "rk4.toml"), "--out", str(tmp_path / "o"), "--budget-s", "30"]) == 2
    err = capsys.readouterr().err
    assert "rk4 with dt = 0.01 would leave the domain D" in err
    assert len(runs) == 1 and not (tmp_path / "o").exists()


def test_the_attractor_option_holds_when_the_scenario_reaches_as_given():
    sc = armnav.paper_example()
    p = armnav.plan(sc, budget_s=30, attractor="landmark", max_trials=3)
    assert p.attractor == "landmark" and p.scenario.control.attractor == "landmark"
    assert p.result.scenario.control.attractor == "landmark"


def _slow_rk4(t_final=100.0):
    """The paper's example under RK4 with a tiny step: a run of many minutes."""
    sc = armnav.paper_example(t_final=t_final)
    return sc.replace(simulation=armnav.Simulation(t_final=t_final, method="rk4", dt=1e-4))


def test_a_budget_bounds_the_run_of_the_scenario_as_given(tmp_path, capsys):
    """The run of the scenario as given is cut at the budget (it once was a whole run: 287 s
    past a budget of 5 s); plan stops cleanly with what it has, says so, exits 1."""
    import time
    from armnav.cli.commands import main
    armnav.simulate(_slow_rk4(t_final=0.01))   # compiled first: a compile in progress cannot be cut
    (tmp_path / "slow.toml").write_text(_slow_rk4().to_toml())
    start = time.perf_counter()
    code = main(["plan", str(tmp_path / "slow.toml"), "--out", str(tmp_path / "o"), "--budget-s", "0.5",
                 "--no-plots"])
    took = time.perf_counter() - start
    assert code == 1
    assert took < 30, took   # generous: the run alone would take many minutes
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "out of budget" in line]
    assert len(lines) == 1 and "during the run of the scenario as given" in lines[0], err
    info = json.loads((tmp_path / "o" / "plan.json").read_text())
    assert info["reached"] is False and info["out_of_budget"] == "during the run of the scenario as given"
    assert [a["stage"] for a in info["attempts"]] == ["given"]
    assert "budget of 0.5 s" in info["reason"]
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["status"] == "failed" and "out of wall-clock time" in summary["message"]


def test_the_final_run_is_bounded_by_what_is_left(monkeypatch):
    """Every run plan makes gets what is left of the budget as its max_wall_s, the final run
    of planned.toml included; with none left, the best trial is the result, said so."""
    import sys
    simulate_module = importlib.import_module("armnav.run.driver")   # also when run alone
    real = simulate_module.simulate
    calls = []

    def spy(sc, **kw):
        calls.append((sc.simulation.stop_on_stall, kw.get("max_wall_s")))
        return real(sc, **kw)
    monkeypatch.setattr(simulate_module, "simulate", spy)
    sc = _pose(armnav.paper_example(), 1)
    p = plan(sc, budget_s=30.0, attractor="target", max_trials=150)
    assert p.reached and p.out_of_budget is None
    assert calls[-1][0] is False   # the final run: as `armnav run planned.toml`, no stop on stall
    walls = [w for _, w in calls]
    assert all(w is not None and 0 < w <= 30.0 for w in walls)
    assert walls == sorted(walls, reverse=True)   # each gets what is left: less and less

    # the same plan, its final run out of budget (as if it had been cut at the budget)
    def cut_final(sc, **kw):
        if not sc.simulation.stop_on_stall:   # the final run
            kw["max_wall_s"] = 1e-9
        return real(sc, **kw)
    monkeypatch.setattr(simulate_module, "simulate", cut_final)
    q = plan(sc, budget_s=30.0, attractor="target", max_trials=150)
    assert not q.reached and q.out_of_budget == "during the final run of planned.toml"
    assert q.scenario == p.scenario   # the best plan is kept, with its trial run as the result
    assert q.result.status == "reached" and q.result.scenario.simulation.stop_on_stall
    assert "ran out during the final run" in q.reason and "trial run reached" in q.reason
    assert "final" not in [a.stage for a in q.attempts]   # no final run was completed
