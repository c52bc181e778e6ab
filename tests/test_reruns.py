"""Output ownership: a command never removes a file it reads nor another command's outputs, and
every output (a folder or a single file) can be written again: the README tour runs twice in
a row in one folder, exit codes the same, nothing lost."""

import json
import re
import shlex
from pathlib import Path

import pytest

from armnav.cli.commands import main

ROOT = Path(__file__).resolve().parents[1]

# options that keep each tour command short (only those the command takes)
FAST = {
    "run": ["--no-progress", "--no-plots"],
    "sweep": ["--samples", "3", "--workers", "1", "--t-final", "1", "--no-plots"],
    "tune": ["--trials", "2", "--poses", "1", "--workers", "1"],
    "plan": ["--budget-s", "30", "--no-plots"],   # reaches as given: the budget is not spent
    "physics": ["--t-final", "0.05", "--no-plots", "--no-progress"],
    "compare": ["--poses", "2", "--methods", "lbcs", "--t-final", "2", "--no-plots", "--no-progress"],
    "compare --problem": ["--runs", "1", "--methods", "rrt-connect,lbcs", "--budget-s", "5"],   # OMPL's problems
}


def _tour():
    readme = (ROOT / "README.md").read_text()
    block = readme.split("## A short tour", 1)[1].split("```sh\n", 1)[1].split("```", 1)[0]
    for line in block.splitlines():
        words = shlex.split(line.split("#")[0])
        if words[:1] != ["armnav"] or "--help" in words or words[1] == "view":   # view: a server
            continue
        fast = FAST.get(f"{words[1]} --problem" if "--problem" in words else words[1], [])
        yield words[1:] + fast + (["--duration", "1", "--fps", "5"] if "--animate" in words else [])
        # the "then:" of a comment is part of the tour
        then = re.search(r"then: (armnav [^;#]+)$", line)
        if then:
            yield shlex.split(then.group(1))[1:] + FAST["run"]


def _files(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.stat().st_size for p in sorted(folder.rglob("*"))
            if p.is_file() and ".armnav-stage-" not in str(p) and p.name != "MUJOCO_LOG.TXT"}


@pytest.mark.slow
def test_the_readme_tour_runs_twice_in_one_folder(tmp_path, monkeypatch, capsys):
    pytest.importorskip("optuna")
    pytest.importorskip("mujoco")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    commands = list(_tour())
    assert len(commands) >= 12
    codes = []
    for attempt in range(2):
        codes.append([])
        for args in commands:
            code = main(args)
            err = capsys.readouterr().err
            assert code != 2, f"pass {attempt + 1}: armnav {shlex.join(args)} exited 2: {err}"
            codes[-1].append(code)
        files = _files(tmp_path)
        if attempt == 0:
            first = files
    assert codes[0] == codes[1]
    # exit 0 throughout, but for the paper's own rule (it stalls, as documented) and the
    # shortened physics run (1: not reached in 0.05 s)
    for args, code in zip(commands, codes[1]):
        assert code == (1 if "paper" in args or args[0] == "physics" else 0), (args, code)
    assert set(first) <= set(files), sorted(set(first) - set(files))
    for name in ("my.toml", "arm.urdf", "arm.xml", "tune-out/best.toml", "plan-out/planned.toml",
                 "plan-out/plan.json", "tune-out/report.json"):
        assert (tmp_path / name).is_file(), name


@pytest.fixture
def planned(tmp_path):
    out = tmp_path / "P"
    assert main(["plan", "--out", str(out), "--budget-s", "0", "--no-plots"]) in (0, 1)
    return out


@pytest.mark.slow
def test_a_run_into_the_plan_folder_keeps_the_plan(planned, capsys):
    before = (planned / "planned.toml").read_text(), (planned / "plan.json").read_text()
    assert main(["run", str(planned / "planned.toml"), "--out", str(planned), "--no-plots"]
                + FAST["run"]) in (0, 1)
    err = capsys.readouterr().err
    assert ((planned / "planned.toml").read_text(), (planned / "plan.json").read_text()) == before
    # what it replaced of the plan's it says, naming both
    assert "replaced summary.json, trajectory.csv (written by `armnav plan`)" in err
    owners = json.loads((planned / ".armnav-outputs.json").read_text())["owners"]
    assert owners == {"plan": ["planned.toml", "plan.json"], "run": ["summary.json", "trajectory.csv"]}
    # a run again, with fewer outputs, removes only its own stale files
    assert main(["run", str(planned / "planned.toml"), "--out", str(planned), "--t-final", "2"]) in (0, 1)
    assert (planned / "workspace.png").is_file()
    assert main(["run", str(planned / "planned.toml"), "--out", str(planned), "--no-plots"]
                + FAST["run"]) in (0, 1)
    assert sorted(p.name for p in planned.iterdir()) == [".armnav-outputs.json", "plan.json", "planned.toml",
                                                         "summary.json", "trajectory.csv"]


def test_an_output_that_is_the_commands_own_input_is_refused(planned, capsys, tmp_path):
    text = (planned / "planned.toml").read_text()
    assert main(["plan", str(planned / "planned.toml"), "--out", str(planned), "--budget-s", "0"]) == 2
    err = capsys.readouterr().err
    assert "which this command reads" in err and "planned.toml" in err, err
    for option, name in (("--urdf", "planned.toml"), ("--mjcf", "planned.toml")):
        assert main(["export", str(planned / "planned.toml"), option, str(planned / name)]) == 2
        assert "which this command reads" in capsys.readouterr().err
    traj = tmp_path / "s.json"
    traj.write_text((planned / "planned.toml").read_text())   # a scenario named .json
    assert main(["run", str(traj), "--out", str(tmp_path / "r"), "--trajectory", str(traj)] + FAST["run"]) == 2
    assert "which this command reads" in capsys.readouterr().err
    assert (planned / "planned.toml").read_text() == text


@pytest.mark.slow
def test_a_tune_folders_best_toml_survives_a_run_into_it(tmp_path, capsys):
    pytest.importorskip("optuna")
    out = tmp_path / "T"
    assert main(["tune", "--out", str(out)] + FAST["tune"]) == 0
    kept = {n: (out / n).read_bytes() for n in ("best.toml", "report.json", "report.md")}
    assert main(["run", str(out / "best.toml"), "--out", str(out)] + FAST["run"]) in (0, 1)
    assert {n: (out / n).read_bytes() for n in kept} == kept
    # tuning best.toml into its own folder would replace what it reads: refused before any trial
    assert main(["tune", str(out / "best.toml"), "--out", str(out)] + FAST["tune"]) == 2
    assert "which this command reads" in capsys.readouterr().err
    assert {n: (out / n).read_bytes() for n in kept} == kept


@pytest.mark.parametrize("args", [["example", "--out", "{}"], ["export", "--urdf", "{}"], ["export", "--mjcf", "{}"]])
def test_a_single_file_output_is_replaced(tmp_path, capsys, args):
    target = tmp_path / "sub" / "x.out"
    target.parent.mkdir()
    argv = [a.format(target) for a in args]
    assert main(argv) == 0
    first = target.read_bytes()
    assert main(argv) == 0, capsys.readouterr().err     # armnav's own file, unchanged: written again
    assert target.read_bytes() == first
    # listed beside it (its content hash too); no temporary left
    assert sorted(p.name for p in target.parent.iterdir()) == [".armnav-outputs.json", "x.out"]
    target.write_text("old")                            # edited since: the user's now (issue 27)
    assert main(argv) == 2 and "was changed since" in capsys.readouterr().err
    assert target.read_text() == "old"
    assert main(argv + ["--force"]) == 0
    assert target.read_bytes() == first


@pytest.mark.slow
def test_a_trajectory_file_is_replaced(tmp_path, capsys):
    traj = tmp_path / "t.json"
    argv = ["run", "--out", str(tmp_path / "o"), "--no-plots", "--trajectory", str(traj)] + FAST["run"]
    assert main(argv) in (0, 1)
    assert main(argv) in (0, 1), capsys.readouterr().err
    assert json.loads(traj.read_text()) and traj.with_suffix(".csv").is_file()


def test_a_file_output_over_another_commands_output_says_so_and_takes_it_over(planned, capsys):
    target = planned / "plan.json"
    assert main(["export", "--urdf", str(target)]) == 0
    err = capsys.readouterr().err
    assert "replaced 'plan.json' (written by `armnav plan`" in err, err
    owners = json.loads((planned / ".armnav-outputs.json").read_text())["owners"]
    assert "plan.json" not in owners["plan"]
    # the plan's next run into its folder writes plan.json again; a run's stale-file removal
    # never takes the URDF for its own
    assert main(["run", str(planned / "planned.toml"), "--out", str(planned), "--no-plots"] + FAST["run"]) in (0, 1)
    assert target.read_text().startswith("<?xml")


def test_tune_storage_that_is_the_scenario_is_refused(tmp_path, capsys):
    pytest.importorskip("optuna")
    src = tmp_path / "s.toml"
    assert main(["example", "--out", str(src)]) == 0
    text = src.read_text()
    assert main(["tune", str(src), "--out", str(tmp_path / "t"), "--storage", f"sqlite:///{src}"]
                + FAST["tune"]) == 2
    assert "the scenario file this command reads" in capsys.readouterr().err
    assert src.read_text() == text


def test_compare_never_replaces_the_poses_it_reads(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "--out", str(out)] + FAST["compare"]) == 0
    before = (out / "compare.csv").read_text()
    assert main(["compare", "--poses-from", str(out / "compare.csv"), "--pose", "1", "--out", str(out)]
                + FAST["compare"]) == 2
    assert "which this command reads" in capsys.readouterr().err
    assert (out / "compare.csv").read_text() == before
    assert main(["compare", "--poses-from", str(out / "compare.csv"), "--pose", "1", "--out", str(tmp_path / "r")]
                + FAST["compare"]) == 0
