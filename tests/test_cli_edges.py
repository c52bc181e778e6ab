"""Smaller CLI guarantees: the ordering warning once, stall messages that tell a slow arm from
a stuck one, and the exit codes of sweep and tune."""

import sys
from dataclasses import replace

import pytest

import armnav
from armnav.cli.commands import main


def swapped_landmarks(t_final=0.2):
    d = armnav.paper_example(t_final=t_final).to_toml()
    d = d.replace("center = [26.0, 10.0]", "center = [TMP]").replace("center = [24.0, 17.0]", "center = [26.0, 10.0]")
    return d.replace("center = [TMP]", "center = [24.0, 17.0]")


def test_the_ordering_warning_is_printed_once_whatever_the_overrides(tmp_path, capsys):
    p = tmp_path / "w.toml"
    p.write_text(swapped_landmarks())
    main(["run", str(p), "--out", str(tmp_path / "o"), "--no-plots", "--t-final", "0.1", "--method", "scipy",
          "--switching", "reach", "--no-progress"])
    assert capsys.readouterr().err.count("armnav: warning: landmarks break Def. 3's ordering") == 1
    main(["sweep", str(p), "--samples", "2", "--workers", "1", "--t-final", "0.1", "--no-plots",
          "--out", str(tmp_path / "s")])
    assert capsys.readouterr().err.count("armnav: warning: landmarks break Def. 3's ordering") == 1


def test_a_slow_arm_is_not_blamed_on_a_local_minimum():
    sc = armnav.paper_example(t_final=20.0)
    held = armnav.simulate(sc.replace(control=replace(sc.control, max_joint_speed=1e-12)))
    assert held.status == "stalled" and "local minimum" not in held.message
    assert "held back" in held.stall["reason"] and "max_joint_speed allows 1e-12" in held.message
    slow = armnav.simulate(sc.replace(control=replace(sc.control, gain=1e-12)))
    assert slow.status == "stalled" and "local minimum" not in slow.message
    assert "slow rather than stuck" in slow.stall["reason"]
    # the real local minimum of the paper's rule is still called one
    stuck = armnav.simulate(sc.replace(control=replace(sc.control, switching="paper")))
    assert "L_1 has a local minimum there" in stuck.message


@pytest.fixture
def short_toml(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(armnav.paper_example(t_final=0.3, stop_on_stall=True).to_toml())
    return p


def test_sweep_exit_codes(short_toml, tmp_path, second_run_raises):
    # runs that stall or time out are outcomes, not errors: 0
    assert main(["sweep", str(short_toml), "--samples", "3", "--workers", "1", "--no-plots",
                 "--out", str(tmp_path / "a")]) == 0
    second_run_raises("boom")
    # a run that ended `failed`: done, but 1
    assert main(["sweep", str(short_toml), "--samples", "3", "--workers", "1", "--no-plots",
                 "--out", str(tmp_path / "b")]) == 1


@pytest.mark.slow
def test_tune_exits_0_when_tuning_poses_fail(short_toml, tmp_path, capsys):
    # t_final = 0.3: no pose reaches the target, which is the study's finding, not an error
    assert main(["tune", str(short_toml), "--trials", "2", "--poses", "2", "--workers", "1",
                 "--out", str(tmp_path / "t")]) == 0
    out = capsys.readouterr().out
    assert "best trial" in out
    wrote = out.split("; wrote ")[1].split(" to ")[0].split(", ")   # every file it writes, study.db too
    assert "study.db" in wrote and all((tmp_path / "t" / name).is_file() for name in wrote)
