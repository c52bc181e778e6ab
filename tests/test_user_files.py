"""A command never replaces a file it did not write (issue 27): every output name of every
command, taken by a file of the user's, is refused in one line before any work, naming the
file, unless --force; a file armnav wrote and the user edited since is the user's; reruns into
armnav's own folders and files work as before."""

import json
from pathlib import Path

import pytest

from armnav.cli import commands as cli
from armnav.present import output_folders as outputs
from armnav.comparison.report import OUTPUTS as COMPARE_OUTPUTS
from armnav.studies.plan import Plan
from armnav.studies.sweep import FIGURES as SWEEP_FIGURES
from conftest import run_cli

MINE = "MINE: the user's own file\n"
RUN = ["--t-final", "0.3", "--no-progress"]

# every command that writes, its output names, and the options that make it write them all
# (a name is (folder-relative name, extra arguments))
RUN_NAMES = list(cli.RUN_OUTPUTS) + list(cli.FIGURES) + list(cli.ANIMATION) + [cli.REPORT]
CASES = (
    [("run", n, ["run", "--out", "{d}", "--animate", "--html"] + RUN) for n in RUN_NAMES]
    + [("run --trajectory", n, ["run", "--out", "{d}/o", "--no-plots", "--trajectory", "{d}/t.json"] + RUN)
       for n in ("t.json", "t.csv")]
    + [("plan", n, ["plan", "--out", "{d}", "--budget-s", "0"]) for n in Plan.OUTPUTS + Plan.FIGURES]
    + [("physics", n, ["physics", "--out", "{d}", "--animate", "--t-final", "0.05", "--no-progress"])
       for n in ("summary.json", "trajectory.csv", "arm.xml", "workspace.png", "angles.png", "tracking.png")
       + cli.ANIMATION]
    + [("sweep", n, ["sweep", "--out", "{d}", "--samples", "2", "--workers", "1", "--t-final", "0.3"])
       for n in ("sweep.csv", "summary.json") + SWEEP_FIGURES]
    + [("tune", n, ["tune", "--out", "{d}", "--trials", "1", "--poses", "1", "--workers", "1"])
       for n in ("best.toml", "report.json", "report.md")]
    + [("compare", n, ["compare", "--out", "{d}", "--poses", "1", "--methods", "lbcs", "--t-final", "2"])
       for n in COMPARE_OUTPUTS]
    + [("example", "my.toml", ["example", "--out", "{d}/my.toml"]),
       ("export --urdf", "arm.urdf", ["export", "--urdf", "{d}/arm.urdf"]),
       ("export --mjcf", "arm.xml", ["export", "--mjcf", "{d}/arm.xml"])]
)
NEEDS = {"physics": "mujoco", "tune": "optuna"}


@pytest.fixture
def no_work(monkeypatch):
    """Any simulation, sweep, trial or comparison run is a failure: the refusal comes first."""
    import importlib

    def boom(*a, **k):
        raise AssertionError("the work started")
    monkeypatch.setattr(importlib.import_module("armnav.run.driver"), "simulate", boom)
    monkeypatch.setattr(importlib.import_module("armnav.comparison.harness"), "_run_methods", boom, raising=False)
    for module in ("armnav.studies.sweep", "armnav.studies.tune"):
        monkeypatch.setattr(importlib.import_module(module), "open_executor", boom)


def _argv(args, d):
    return [a.format(d=d) for a in args]


def test_the_cases_cover_every_output_name():
    """The list above is every name each command's own code writes (so a new output is a new case)."""
    names = {c: {n for cc, n, _ in CASES if cc == c} for c, _, _ in CASES}
    assert names["run"] == set(RUN_NAMES)
    assert names["plan"] == set(Plan.OUTPUTS + Plan.FIGURES)
    assert names["compare"] == set(COMPARE_OUTPUTS)
    assert names["sweep"] == {"sweep.csv", "summary.json", *SWEEP_FIGURES}
    commands = {c.split()[0] for c, _, _ in CASES}
    writers = {name for name, p in cli.build_parser()._subparsers._group_actions[0].choices.items()
               if any(a.dest == "force" for a in p._actions)}
    assert commands == writers == {"run", "plan", "physics", "sweep", "tune", "compare", "example", "export"}


@pytest.mark.parametrize("command, name, args", CASES, ids=[f"{c}:{n}" for c, n, _ in CASES])
def test_a_user_file_under_an_output_name_survives(tmp_path, capsys, no_work, command, name, args):
    if command in NEEDS:
        pytest.importorskip(NEEDS[command])
    d = tmp_path / "d"
    target = d / name
    target.parent.mkdir(parents=True)
    target.write_text(MINE)
    code, _, err = run_cli(_argv(args, d), capsys)
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("armnav: error: "), err
    assert (repr(name) in err or repr(str(target)) in err) and "armnav did not write" in err and "--force" in err, err
    assert target.read_text() == MINE
    assert sorted(p.name for p in d.iterdir()) == [name]        # nothing else written, no manifest


def test_a_user_trajectory_csv_beside_the_scenario_survives(tmp_path, capsys, no_work):
    """`armnav run d/s.toml --out d`: d/trajectory.csv is the user's (issue 27's report)."""
    code, _, _ = run_cli(["example", "--out", str(tmp_path / "s.toml")], capsys)
    assert code == 0
    (tmp_path / "trajectory.csv").write_text(MINE)
    code, _, err = run_cli(["run", str(tmp_path / "s.toml"), "--out", str(tmp_path), "--no-plots"] + RUN, capsys)
    assert code == 2 and "'trajectory.csv' in it is a file armnav did not write" in err, err
    assert (tmp_path / "trajectory.csv").read_text() == MINE


def test_force_replaces_a_user_file(tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    (d / "summary.json").write_text(MINE)
    code, _, err = run_cli(["run", "--out", str(d), "--no-plots", "--force"] + RUN, capsys)
    assert code in (0, 1), err
    assert json.loads((d / "summary.json").read_text())["n_links"] == 6
    # now armnav's: the next run needs no --force
    assert run_cli(["run", "--out", str(d), "--no-plots"] + RUN, capsys)[0] in (0, 1)
    (tmp_path / "my.toml").write_text(MINE)
    assert run_cli(["example", "--out", str(tmp_path / "my.toml"), "--force"], capsys)[0] == 0
    assert (tmp_path / "my.toml").read_text().startswith("# The paper's")


def test_an_edited_output_is_the_users(tmp_path, capsys):
    my = tmp_path / "my.toml"
    assert run_cli(["example", "--out", str(my)], capsys)[0] == 0
    assert run_cli(["example", "--out", str(my)], capsys)[0] == 0      # unchanged: armnav's, rewritten
    my.write_text(my.read_text().replace("t_final = 500.0", "t_final = 50.0"))
    edited = my.read_text()
    code, _, err = run_cli(["example", "--out", str(my)], capsys)
    assert code == 2 and "was changed since `armnav example --out` wrote it" in err, err
    assert my.read_text() == edited
    # a folder's output, edited, is refused the same; and a stale one the user edited is not removed
    d = tmp_path / "d"
    assert run_cli(["run", "--out", str(d)] + RUN, capsys)[0] in (0, 1)
    (d / "angles.png").write_bytes(b"my own picture")
    code, _, err = run_cli(["run", "--out", str(d)] + RUN, capsys)
    assert code == 2 and "'angles.png' in it was changed since `armnav run` wrote it" in err, err
    assert run_cli(["run", "--out", str(d), "--no-plots"] + RUN, capsys)[0] in (0, 1)
    assert (d / "angles.png").read_bytes() == b"my own picture"
    assert not (d / "workspace.png").exists()                            # armnav's stale figure: removed


def test_single_files_are_listed_beside_them_and_no_folder_command_removes_them(tmp_path, capsys):
    urdf = tmp_path / "arm.urdf"
    assert run_cli(["export", "--urdf", str(urdf)], capsys)[0] == 0
    manifest = json.loads((tmp_path / outputs.MANIFEST).read_text())
    assert manifest["owners"] == {"export --urdf": ["arm.urdf"]}
    assert manifest["sha256"]["arm.urdf"] == outputs.digest(urdf)
    assert run_cli(["run", "--out", str(tmp_path), "--no-plots"] + RUN, capsys)[0] in (0, 1)
    assert run_cli(["run", "--out", str(tmp_path), "--no-plots", "--t-final", "0.2", "--no-progress"],
                   capsys)[0] in (0, 1)
    assert urdf.read_text().startswith("<?xml")


def test_a_manifest_from_before_the_hashes_is_trusted(tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    (d / "summary.json").write_text("{}")
    (d / outputs.MANIFEST).write_text(json.dumps({"owners": {"run": ["summary.json"]}}))
    code, _, err = run_cli(["run", "--out", str(d), "--no-plots"] + RUN, capsys)
    assert code in (0, 1), err
    assert "sha256" in json.loads((d / outputs.MANIFEST).read_text())
