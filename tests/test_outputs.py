"""Output folders and files: refused up front when unusable, owned while in use, a consistent
set afterwards (stale armnav files removed, user files kept), nothing half-written."""

import errno
import json
import os
import sys
from pathlib import Path

import pytest

import armnav
from armnav.support import files
from armnav.present import output_folders as outputs
from armnav.cli.commands import main

FAST = ["--t-final", "0.3", "--no-progress"]


@pytest.fixture
def no_work(monkeypatch):
    """Any simulation is a test failure: the error must come before the work."""
    def boom(*a, **k):
        raise AssertionError("the simulation ran")
    import importlib
    monkeypatch.setattr(importlib.import_module("armnav.run.driver"), "simulate", boom)   # also when run alone


def one_error_line(capsys):
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("armnav: error: ") and "Traceback" not in err, err
    return err


def hidden(folder):
    return sorted(p.name for p in Path(folder).iterdir() if p.name.startswith("."))


@pytest.mark.parametrize("name", ["trajectory.json", "summary.json"])
def test_trajectory_colliding_with_the_runs_own_files_is_refused(tmp_path, capsys, no_work, name):
    out = tmp_path / "out"
    # trajectory.json's CSV is OUT/trajectory.csv; summary.json is the summary itself
    code = main(["run", "--out", str(out), "--trajectory", str(out / name)] + FAST)
    assert code == 2 and "one of the run's own outputs" in one_error_line(capsys)
    assert not out.exists()


def test_trajectory_that_is_the_out_folder_is_refused(tmp_path, capsys, no_work, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--out", "t.json", "--trajectory", "t.json"] + FAST) == 2
    assert "is the `--out` folder itself" in one_error_line(capsys)
    assert not (tmp_path / "t.json").exists()


def test_a_folder_in_use_by_a_live_run_is_refused(tmp_path, capsys, no_work):
    out = tmp_path / "out"
    with outputs.OutputFolder(out, "run"):     # another run holds it
        assert main(["run", "--out", str(out), "--no-plots"] + FAST) == 2
        assert "in use by another armnav run" in one_error_line(capsys)
    assert not out.exists()                    # the lock went with its owner, and the empty folder it made


def test_stale_armnav_outputs_are_removed_and_user_files_kept(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", "--out", str(out)] + FAST) in (0, 1)
    assert (out / "workspace.png").exists()
    (out / "notes.txt").write_text("mine")
    assert main(["run", "--out", str(out), "--no-plots"] + FAST) in (0, 1)
    assert sorted(p.name for p in out.iterdir()) == [".armnav-outputs.json", "notes.txt", "summary.json",
                                                    "trajectory.csv"]
    # a sweep into the same folder owns only its own files: it replaces the run's summary.json
    # (and says so) and leaves the run's trajectory.csv
    capsys.readouterr()
    assert main(["sweep", "--samples", "2", "--workers", "1", "--out", str(out), "--no-plots"] + FAST[:2]) == 0
    assert "replaced summary.json (written by `armnav run`)" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == [".armnav-outputs.json", "notes.txt", "summary.json",
                                                    "sweep.csv", "trajectory.csv"]


def test_a_folder_from_before_manifests_is_cleaned_of_armnavs_files_only(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text(json.dumps({"status": "reached", "n_links": 6}))
    (out / "workspace.png").write_bytes(b"old")
    (out / "animation.gif").write_bytes(b"old")
    (out / "mine.png").write_bytes(b"mine")
    assert main(["run", "--out", str(out), "--no-plots"] + FAST) in (0, 1)
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "mine.png", "summary.json", "trajectory.csv"]


def test_a_write_that_fails_late_is_one_line_and_leaves_the_old_set(tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    assert main(["run", "--out", str(out), "--no-plots"] + FAST) in (0, 1)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(out / "workspace.png"))
    monkeypatch.setattr(armnav.Result, "save_figures", full)
    assert main(["run", "--out", str(out), "--t-final", "0.4", "--no-progress"]) == 2
    err = one_error_line(capsys)
    assert "No space left on device" in err and "workspace.png" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before   # nothing new, nothing half-written


def test_out_that_is_a_file_or_inside_a_file(tmp_path, capsys, no_work):
    f = tmp_path / "f"
    f.write_text("x")
    assert main(["run", "--out", str(f)] + FAST) == 2
    assert "is an existing file, not a folder" in one_error_line(capsys)
    assert main(["sweep", "--out", str(f / "sub")] + FAST[:2]) == 2
    assert "is a file, not a folder" in one_error_line(capsys)
    assert main(["tune", "--out", str(f)] + FAST[:2]) == 2
    one_error_line(capsys)
    assert main(["export", "--urdf", str(tmp_path)]) == 2
    assert "is an existing folder, not a file" in one_error_line(capsys)
    assert f.read_text() == "x"


def test_names_too_long_and_a_full_disk_are_refused_before_the_work(tmp_path, capsys, no_work, monkeypatch):
    long = tmp_path / ("x" * 300)
    assert main(["run", "--out", str(long)] + FAST) == 2
    err = one_error_line(capsys)
    assert "300 bytes, longer than the file system allows (255)" in err and "x" * 150 not in err   # quoted short
    assert main(["run", "--out", str(tmp_path / "o"), "--trajectory", str(tmp_path / ("y" * 260 + ".json"))]
                + FAST) == 2
    one_error_line(capsys)

    class Full:
        f_bavail, f_frsize, f_flag = 3, 4096, 0
    monkeypatch.setattr(os, "statvfs", lambda p: Full())
    assert main(["run", "--out", str(tmp_path / "o")] + FAST) == 2
    assert "only 12288 bytes free" in one_error_line(capsys)
    assert not (tmp_path / "o").exists()


def test_an_unwritable_folder_is_refused_before_the_work(tmp_path, capsys, no_work):
    """CI runs as root, who may write in a folder of mode 0500: the folder that every user
    fails to write in is one in sysfs (no new entries, root's included; read-only in a
    container). A user without root's override also meets the 0500 folder."""
    target = Path("/sys") / f"armnav-test-{os.getpid()}" / "out"
    with pytest.raises(OSError):
        os.mkdir(target.parent)              # the premise: nobody can make it, root included
    assert main(["run", "--out", str(target)] + FAST) == 2
    assert f"`--out` {str(target)!r}: " in one_error_line(capsys)
    assert not target.parent.exists()
    if os.geteuid() == 0:
        return
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert main(["run", "--out", str(ro / "out")] + FAST) == 2
        assert "no permission" in one_error_line(capsys)
    finally:
        ro.chmod(0o700)


def test_temporary_names_stay_within_name_max(tmp_path):
    for n in (240, 250, 255):
        p = tmp_path / ("a" * (n - 5) + ".json")
        files.write_text(p, "{}")
        assert p.read_text() == "{}"
    p = tmp_path / ("é" * 120 + ".toml")                    # 245 bytes in UTF-8
    assert main(["example", "--out", str(p)]) == 0 and armnav.load_scenario(p) == armnav.paper_example()
    # no temporary left: the only hidden file is the manifest listing it (issue 27)
    assert [q.name for q in tmp_path.iterdir() if q.name.startswith(".")] == [outputs.MANIFEST]
    with files.Staged() as st:
        st.path(tmp_path / ("b" * 250 + ".png")).write_bytes(b"x")
        assert [q.name for q in st.commit()] == ["b" * 250 + ".png"]


@pytest.mark.slow
def test_tune_input_error_leaves_no_study_behind(tmp_path, capsys):
    out = tmp_path / "t"
    assert main(["tune", "--trials", "1", "--workers", "0", "--out", str(out)] + FAST[:2]) == 2
    one_error_line(capsys)
    assert not out.exists()
    # an error found once study.db exists: the database this command made goes too
    from armnav.studies import tune
    real = tune.open_study

    def failing(*a, **k):
        real(*a, **k)
        raise armnav.ScenarioError("`tune.something` is wrong")
    tune.open_study = failing
    try:
        assert main(["tune", "--trials", "1", "--workers", "1", "--out", str(out)] + FAST[:2]) == 2
    finally:
        tune.open_study = real
    one_error_line(capsys)
    assert not out.exists()
    assert main(["tune", "--trials", "1", "--poses", "1", "--workers", "1", "--out", str(out)] + FAST[:2]) == 0
    assert (out / "study.db").exists() and (out / "best.toml").exists()


def test_no_permission_and_read_only_are_refused_before_the_work(tmp_path, capsys, no_work, monkeypatch):
    access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False)
    assert main(["run", "--out", str(tmp_path / "o")] + FAST) == 2
    assert "no permission to write in" in one_error_line(capsys)
    monkeypatch.setattr(os, "access", access)

    class ReadOnly:
        f_bavail, f_frsize, f_flag = 10 ** 9, 4096, os.ST_RDONLY
    monkeypatch.setattr(os, "statvfs", lambda p: ReadOnly())
    assert main(["sweep", "--out", str(tmp_path / "o")] + FAST[:2]) == 2
    assert "read-only file system" in one_error_line(capsys)
    assert not (tmp_path / "o").exists()


def test_a_device_is_not_replaced_by_an_output(capsys):
    assert main(["export", "--urdf", os.devnull]) == 2
    assert "is not a regular file" in one_error_line(capsys)
    assert Path(os.devnull).exists() and not Path(os.devnull).is_file()


def test_staging_left_by_a_killed_run_is_cleared(tmp_path):
    out = tmp_path / "out"
    old = out / ".armnav-stage-dead"
    old.mkdir(parents=True)
    (old / "sweep.csv").write_text("run\n0\n")
    os.utime(old, (0, 0))
    fresh = out / ".armnav-stage-live"
    fresh.mkdir()
    # a SIGKILLed run's staging names its process, which is gone: cleared at once
    import subprocess
    dead = subprocess.Popen(["true"])
    dead.wait()
    killed = out / f".armnav-stage-{dead.pid}-x1y2"
    killed.mkdir()
    (killed / "summary.json").write_text("{}")
    live = out / f".armnav-stage-{os.getpid()}-x1y2"    # a live process's: kept
    live.mkdir()
    assert main(["run", "--out", str(out), "--no-plots"] + FAST) in (0, 1)
    assert not old.exists() and fresh.exists() and not killed.exists() and live.exists()


def test_a_folder_in_the_way_of_an_output_is_refused_before_the_work(tmp_path, capsys, no_work):
    out = tmp_path / "out"
    (out / "summary.json").mkdir(parents=True)
    (out / "best.toml").mkdir(parents=True)
    for argv, name in ((["run"] + FAST, "summary.json"), (["sweep"] + FAST[:2], "summary.json"),
                       (["tune"] + FAST[:2], "best.toml")):
        assert main(argv + ["--out", str(out)]) == 2
        assert f"'{name}' in it is not a regular file" in one_error_line(capsys)
    assert sorted(p.name for p in out.iterdir()) == ["best.toml", "summary.json"]
    with pytest.raises(SystemExit) as exc:   # argparse's own errors exit from parse_args
        main(["run", "--method", "x" * 100000])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and len(err) < 500


def test_tune_storage_colliding_with_its_outputs_is_refused(tmp_path, capsys):
    out = tmp_path / "t"
    assert main(["tune", "--storage", f"sqlite:///{out / 'best.toml'}", "--out", str(out)] + FAST[:2]) == 2
    assert "is one of tune's own outputs" in one_error_line(capsys)
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.process
@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_report_that_cannot_be_printed_does_not_fail_the_written_run(tmp_path):
    import subprocess
    out = tmp_path / "D"
    with open("/dev/full", "w") as full:
        p = subprocess.run([sys.executable, "-m", "armnav", "run", "--out", str(out), "--no-plots"] + FAST,
                           stdout=full, stderr=subprocess.PIPE, text=True, timeout=300,
                           env={**os.environ, "PYTHONPATH": str(Path(armnav.__file__).parents[1])})
    assert p.returncode == 1, p.stderr          # the run's own outcome (timeout), not 2
    assert "cannot write to standard output" in p.stderr and "nothing new" not in p.stderr
    assert "Traceback" not in p.stderr and "Exception ignored" not in p.stderr
    assert json.loads((out / "summary.json").read_text())["status"] == "timeout"


def test_a_virtual_file_system_is_named_as_such(tmp_path, capsys, no_work, monkeypatch):
    """Issue 27: `--out /proc/x` said "only 0 bytes free"; a file system without storage is the problem."""
    class Proc:
        f_bavail, f_frsize, f_flag, f_blocks = 0, 4096, 0, 0
    monkeypatch.setattr(os, "statvfs", lambda p: Proc())
    assert main(["run", "--out", str(tmp_path / "x")] + FAST) == 2
    err = one_error_line(capsys)
    assert "virtual file system with no storage" in err and "bytes free" not in err, err
    if Path("/proc/self").is_dir():   # the real one, where there is one
        monkeypatch.undo()
        assert main(["run", "--out", "/proc/x"] + FAST) == 2
        assert "virtual file system" in one_error_line(capsys)
