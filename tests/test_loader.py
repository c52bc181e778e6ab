"""The loader under hostile files: every one a one-line ScenarioError (CLI: exit 2), never a
traceback, and messages that quote at most a short prefix of a huge value."""

import os
import subprocess
import sys

import pytest

import armnav
from armnav.cli.commands import main

GOOD = armnav.paper_example(t_final=0.2).to_toml()


def nested(depth, open_="[", close="]"):
    return open_ * depth + "1.0" + close * depth


CASES = {
    "utf16": ("\ufeff" + GOOD).encode("utf-16-le"),
    "utf16-be-no-bom": GOOD.encode("utf-16-be"),
    "utf32": GOOD.encode("utf-32"),
    "latin1": ("# caf\u00e9\n" + GOOD).encode("latin-1"),
    "random": bytes(range(256)) * 8,
    "empty": b"",
    "nul": b"\x00" * 100,
    "int-too-large-for-a-float": GOOD.replace("xi = 0.001", "xi = " + "9" * 400).encode(),
    "int-past-pythons-digit-limit": GOOD.replace("xi = 0.001", "xi = " + "9" * 5000).encode(),
    "huge-int-in-a-list": GOOD.replace("base = [5.0, 5.0]", "base = [5.0, " + "1" * 350 + "]").encode(),
    "deep-array": GOOD.replace("xi = 0.001", "xi = " + nested(3000)).encode(),
    "deep-array-under-the-limit": GOOD.replace("xi = 0.001", "xi = " + nested(100)).encode(),
    "deep-inline-tables": GOOD.replace("xi = 0.001", "xi = " + nested(2000, "{a = ", "}")).encode(),
    "deep-dotted-table": (GOOD + "\n[" + ".".join(["t"] * 3000) + "]\n").encode(),
    "huge-string": GOOD.replace('switching = "reach"', 'switching = "' + "x" * 200000 + '"').encode(),
    "newline-in-a-key": (GOOD + '\n["a\\nb"]\n').encode(),
    "long-list": GOOD.replace("lengths = [4.2, 4.2, 4.2, 4.2, 4.2, 4.2]",
                              "lengths = [" + ", ".join(["4.2"] * 100000) + "]").encode(),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_file_is_one_short_line(tmp_path, capsys, name):
    p = tmp_path / "s.toml"
    p.write_bytes(CASES[name])
    with pytest.raises(armnav.ScenarioError) as exc:
        armnav.load_scenario(p)
    msg = str(exc.value)
    assert "\n" not in msg and len(msg) < 400, msg
    assert main(["run", str(p), "--out", str(tmp_path / "o"), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("armnav: error: ") and len(err) < 500, err
    assert not (tmp_path / "o").exists()


def test_the_messages_say_what_is_wrong(tmp_path):
    def error(name):
        p = tmp_path / f"{name}.toml"
        p.write_bytes(CASES[name])
        with pytest.raises(armnav.ScenarioError) as exc:
            armnav.load_scenario(p)
        return str(exc.value)

    assert "is UTF-16 text: save it as UTF-8" in error("utf16")
    assert "is UTF-32 text" in error("utf32")
    assert "not UTF-8 text: byte 0xe9 at offset 5 (line 1)" in error("latin1")
    assert "`control.xi` must be a number below 1.8e308 in size, got <an integer of 400 digits>" \
        == error("int-too-large-for-a-float")
    assert "`arm.base[1]` must be a number below 1.8e308" in error("huge-int-in-a-list")
    assert "nested too deeply" in error("deep-array") or "levels deep" in error("deep-array")
    assert "`control.xi[0][0]" in error("deep-array-under-the-limit")
    assert "levels deep" in error("deep-dotted-table")
    assert "..." in error("huge-string") and "x" * 100 not in error("huge-string")
    assert "unknown key `'a\\nb'`" in error("newline-in-a-key")


def test_a_utf8_bom_is_accepted(tmp_path):
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + GOOD.encode())
    assert armnav.load_scenario(p) == armnav.paper_example(t_final=0.2)


@pytest.mark.process
@pytest.mark.slow
def test_no_traceback_from_a_real_process(tmp_path):
    for name in ("random", "deep-array", "int-past-pythons-digit-limit"):
        p = tmp_path / f"{name}.toml"
        p.write_bytes(CASES[name])
        r = subprocess.run([sys.executable, "-m", "armnav", "run", str(p), "--out", str(tmp_path / "o")],
                           capture_output=True, text=True, env={**os.environ, "CI": "1"})
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr


@pytest.mark.parametrize("table, command", [
    ("[sweep]\nangle_inset = 1" + "0" * 400, "sweep"),
    ('[sweep]\nvary = ["gain"]\n[sweep.ranges]\ngain = [1, 1' + "0" * 400 + "]", "sweep"),
    ("[tune]\nmin_margin = 1" + "0" * 400, "tune"),
    ("[tune.ranges]\nxi = 1" + "0" * 400, "tune"),
])
def test_huge_integers_in_sweep_and_tune_tables(tmp_path, capsys, table, command):
    p = tmp_path / "s.toml"
    p.write_text(GOOD + "\n" + table + "\n")
    assert main([command, str(p), "--workers", "1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "below 1.8e308" in err and "0" * 100 not in err, err
    assert not (tmp_path / "o").exists()


def test_huge_integers_in_api_options():
    from armnav.present import animation, export
    with pytest.raises(armnav.ScenarioError):
        export.check_rate(10 ** 400)
    with pytest.raises(armnav.ScenarioError):
        animation.check_options(10 ** 400, 1.0)
