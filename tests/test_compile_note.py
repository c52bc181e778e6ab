"""Every command says, in one line before its work, when it must first compile (numba's cache
lacks what it calls), and says nothing when the cache holds it."""

import pytest

from armnav.support import compile_note
from armnav.cli.commands import main

COMMANDS = {
    "run": ["run", "--t-final", "0.2", "--no-plots"],
    "run scipy": ["run", "--t-final", "0.2", "--no-plots", "--method", "scipy"],
    "plan": ["plan", "--budget-s", "0", "--no-plots"],
    "sweep": ["sweep", "--samples", "2", "--workers", "1", "--t-final", "0.2", "--no-plots"],
    "tune": ["tune", "--trials", "1", "--poses", "1", "--workers", "1", "--t-final", "0.2"],
    "physics": ["physics", "--t-final", "0.05", "--no-plots"],
}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in ("tune", "physics") else n
                                  for n in sorted(COMMANDS)])   # tune, physics: Optuna's, MuJoCo's import
def test_each_command_says_it_compiles_first(name, tmp_path, capsys, monkeypatch):
    if name == "tune":
        pytest.importorskip("optuna")
    if name == "physics":
        pytest.importorskip("mujoco")
    asked = []

    def pending(functions):
        asked.append(tuple(functions))
        return list(functions)   # as with an empty cache
    monkeypatch.setattr(compile_note, "pending", pending)
    assert main(COMMANDS[name] + ["--out", str(tmp_path / "o")]) in (0, 1)
    err = capsys.readouterr().err.splitlines()
    notes = [line for line in err if line.startswith("armnav: compiling")]
    assert len(notes) == 1 and " s on 2 cores" in notes[0], err
    command = name.split()[0]
    expected = compile_note.NEEDS[command][0] if name != "run scipy" else compile_note.WITHOUT_KERNEL[0]
    assert asked == [expected]
    for ref in expected:   # every listed function exists and is cached on disk by numba
        assert hasattr(compile_note._dispatcher(ref), "_cache"), ref


def test_a_bad_input_prints_no_notice(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(compile_note, "pending", lambda functions: list(functions))
    assert main(["sweep", "--samples", "0", "--out", str(tmp_path / "o")]) == 2
    assert "compiling" not in capsys.readouterr().err


def test_nothing_to_say_with_a_warm_cache(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(compile_note, "pending", lambda functions: [])
    assert main(["run", "--t-final", "0.2", "--no-plots", "--out", str(tmp_path / "o")]) in (0, 1)
    assert "compiling" not in capsys.readouterr().err
