"""Hostile values for issue 26's keys through the command line: each is refused before any work
in one line naming the field (in backticks) and the value, exit 2, no traceback and no output
folder. These are the cases an outside attack found that the loader or the scale check let
through (tests/test_scenario_keys.py has the ordinary ones)."""

import copy

import pytest

from armnav.cli.commands import main
from armnav.scenario.toml_writer import toml_text

ARM = {
    "arm": {"base": [0.0, 0.0], "lengths": [1.0, 1.0, 1.0, 1.0], "initial_angles": [0.1, 0.1, 0.1, 0.1],
            "angle_limits": [[-3.0, 3.0]] * 4, "self_collision": True, "link_radius": 0.02},
    "target": {"center": [-2.0, 1.0], "radius": 0.1, "eta": 1.0},
    "control": {"xi": 0.01, "gain": 1.0, "tau": 1e-4},
    "simulation": {"t_final": 0.05},
    "obstacles": [{"polygon": [[1.5, 0.6], [2.5, 0.6], [2.5, 0.9], [1.5, 0.9]]},   # 0.3 above P_2
                  {"segment": [[1.0, 0.4], [2.0, 0.5]]}],
    "workspace": {"bounds": [[-4.2, 4.2], [-1.0, 4.2]]},
}


def _set(path, value):
    def change(tables):
        cur = tables
        for key in path[:-1]:
            cur = cur[key]
        cur[path[-1]] = value
    return change


def _refused_by_the_command_line(tmp_path, capsys, change, field, words, command="run"):
    tables = copy.deepcopy(ARM)
    change(tables)
    path = tmp_path / "hostile.toml"
    path.write_text(toml_text(tables))
    out = tmp_path / "out"
    argv = {"run": ["run", str(path), "--out", str(out), "--no-plots"],
            "export": ["export", str(path), "--urdf", str(out)]}[command]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert f"`{field}`" in err and words in err, err
    assert not out.exists()
    return err


@pytest.mark.parametrize("command", ["run", "export"])
def test_a_polygon_whose_squares_overflow_is_refused_not_a_traceback(tmp_path, capsys, command):
    # a valid triangle far out: its turn test squared 1e200 (OverflowError, a traceback) before
    err = _refused_by_the_command_line(
        tmp_path, capsys, _set(("obstacles", 0, "polygon"), [[1e200, 1e200], [1.1e200, 1e200], [1e200, 1.1e200]]),
        "obstacles[0].polygon", "1e+200", command)
    assert "overflow" in err


def test_a_wall_too_far_for_float64_is_named_not_said_to_touch_at_nan(tmp_path, capsys):
    # its distance to the arm overflowed to nan, and the message said it touched link 1 "nan" away
    err = _refused_by_the_command_line(tmp_path, capsys, _set(("obstacles", 1, "segment"), [[1e300, 1e300], [-1e300, 1e300]]),
                                       "obstacles[1].segment", "1e+300")
    assert "overflow" in err and "touches" not in err and "nan" not in err


@pytest.mark.parametrize("field, path, value", [
    ("obstacles[0].beta", ("obstacles", 0, "beta"), 1e300),
    ("obstacles[1].beta", ("obstacles", 1, "beta"), 1e300),
    ("workspace.beta", ("workspace", "beta"), 1e305),
])
def test_a_geometric_barrier_weight_that_overflows_at_the_start_is_named(tmp_path, capsys, field, path, value):
    # the scale check summed the disks' barriers only: these ran, "failed at t = 0" blaming the
    # lengths, gain, xi, tau or eta, and wrote an output folder
    err = _refused_by_the_command_line(tmp_path, capsys, _set(path, value), field, "overflows float64")
    assert f"{value!r}" in err


@pytest.mark.parametrize("field, path, value, words", [
    ("obstacles[0].polygon", ("obstacles", 0, "polygon"), [[1e17, 0.0], [1e17 + 1e3, 0.0], [1e17, 1e3]],
     "has a corner at a coordinate of 1e+17"),
    ("obstacles[1].segment", ("obstacles", 1, "segment"), [[-1e17, -5.0], [1e17, -5.0]],
     "has an end at a coordinate of 1e+17"),
    ("workspace.bounds", ("workspace", "bounds"), [[-1e17, 1e17], [-1.0, 4.2]], "has a side at a coordinate of 1e+17"),
])
def test_a_shape_too_far_for_float64_is_refused_as_a_disk_that_far_is(tmp_path, capsys, field, path, value, words):
    # a disk centred at 1e17 was refused (the coordinates' scale), these ran
    err = _refused_by_the_command_line(tmp_path, capsys, _set(path, value), field, words)
    assert "cannot resolve the arm's shortest link" in err


def test_a_short_wall_far_out_is_not_said_to_have_length_0(tmp_path, capsys):
    err = _refused_by_the_command_line(tmp_path, capsys, _set(("obstacles", 1, "segment"), [[1e20, 0.0], [1e20, 1e6]]),
                                       "obstacles[1].segment", "has length 1e+06, too short to resolve")
    assert "length 0" not in err


# -- OMPL's problems through `armnav compare` --------------------------------------------------------

def test_ompl_problem_with_more_links_than_float64_resolves_is_refused_before_building_it(tmp_path, capsys):
    # n = 10^9 built (n, 2) arrays of joint ranges first: 16 GB, the process was killed (exit 137)
    out = tmp_path / "out"
    assert main(["compare", "--problem", "corridor", "--n", "1000000000", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "`n`" in err and "1000000000" in err and "float64" in err, err
    assert not out.exists()


@pytest.mark.parametrize("option", [["--n", "20"], ["--runs", "3"]])
def test_an_ompl_problem_option_without_problem_is_refused(tmp_path, capsys, option):
    # they were ignored: the paper's example was compared instead, exit 0
    out = tmp_path / "out"
    assert main(["compare", *option, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"`{option[0]}`" in err and "--problem" in err, err
    assert not out.exists()
