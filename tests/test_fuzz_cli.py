"""Fuzzing the loader and the command line with hypothesis-made scenario files, valid and broken.

Each case is the paper's example with a few mutations (a value replaced by one of another type,
huge, tiny, non-finite, unicode, nested; a key removed or added; a table replaced) written in
some encoding (UTF-8, with a BOM, UTF-16, latin-1, with random bytes). Then:

- the loader returns a Scenario or raises ScenarioError, nothing else;
- ``armnav run`` (in-process via cli.main, short t_final) exits 0, 1 or 2, prints no
  traceback, an error is one line, every JSON it wrote is strict JSON, and the output folder
  holds the complete set (exit 0/1) or does not exist (exit 2);
- a few cases also run as real processes.

The normal suite runs ``ARMNAV_FUZZ_EXAMPLES`` (default 80) in-process cases; set it higher for
a longer run, e.g. ``ARMNAV_FUZZ_EXAMPLES=2000 python -m pytest -q tests/test_fuzz_cli.py``.
"""

import contextlib
import faulthandler
import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import armnav
from armnav.cli.commands import main

EXAMPLES = int(os.environ.get("ARMNAV_FUZZ_EXAMPLES", "80"))
PROCESS_EXAMPLES = int(os.environ.get("ARMNAV_FUZZ_PROCESSES", "2"))
COMMON = dict(deadline=None, derandomize=os.environ.get("ARMNAV_FUZZ_RANDOM") is None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                     HealthCheck.function_scoped_fixture])

BASE = armnav.paper_example(t_final=0.2).to_dict()
BASE["simulation"]["stop_on_stall"] = True


# -- a TOML writer that also writes what armnav must refuse --------------------------------

class Digits:
    """An integer literal of ``n`` digits (past Python's 4300-digit conversion limit)."""

    def __init__(self, n):
        self.n = n

    def __repr__(self):
        return f"Digits({self.n})"


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, Digits):
        return "9" * v.n
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def to_toml(data: dict) -> str:
    out = []
    for name, table in data.items():
        key = json.dumps(str(name), ensure_ascii=False)
        if isinstance(table, dict):
            out.append(f"[{key}]")
            out += [f"{json.dumps(str(k), ensure_ascii=False)} = {toml_value(v)}" for k, v in table.items()]
        elif isinstance(table, list) and table and all(isinstance(t, dict) for t in table):
            for t in table:
                out.append(f"[[{key}]]")
                out += [f"{json.dumps(str(k), ensure_ascii=False)} = {toml_value(v)}" for k, v in t.items()]
        else:
            out.insert(0, f"{key} = {toml_value(table)}")
        out.append("")
    return "\n".join(out)


# -- strategies ----------------------------------------------------------------------------

text = st.text(st.characters(blacklist_categories=("Cs",)), max_size=30)
odd_numbers = st.sampled_from([0, -0.0, 1, -1, 1e-300, 5e-324, -1e-300, 1e-12, 1e12, 1e80, 1e200, 1e308,
                               -1e308, math.inf, -math.inf, math.nan, 10 ** 400, -(10 ** 30), 2 ** 63, Digits(5000)])
leaf = st.one_of(odd_numbers, st.floats(allow_nan=True, allow_infinity=True), st.integers(-10 ** 6, 10 ** 6),
                 st.booleans(), text, st.just([]), st.just({}))
values = st.recursive(leaf, lambda kids: st.one_of(st.lists(kids, max_size=4),
                                                    st.dictionaries(text, kids, max_size=3)), max_leaves=6)


def paths(data, prefix=()):
    """Every (table path, key) of the scenario, arrays of tables included."""
    for k, v in data.items():
        yield prefix + (k,)
        if isinstance(v, dict):
            yield from paths(v, prefix + (k,))
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for i, t in enumerate(v):
                yield from paths(t, prefix + (k, i))


ALL = list(paths(BASE))


def scale(v, f):
    if isinstance(v, list):
        return [scale(x, f) for x in v]
    return v * f if isinstance(v, float) and not isinstance(v, bool) else v


@st.composite
def mutated(draw):
    data = json.loads(json.dumps(BASE))
    for _ in range(draw(st.sampled_from([0, 0, 1, 1, 1, 2, 3]))):   # often still valid: runs, not only errors
        path = draw(st.sampled_from(ALL))
        *head, last = path
        node = data
        try:
            for k in head:
                node = node[k]
            kind = draw(st.sampled_from(["replace", "replace", "scale", "scale", "delete", "add"]))
            if kind == "replace":
                node[last] = draw(values)
            elif kind == "scale":
                node[last] = scale(node[last], draw(st.sampled_from([1e-9, 1e-3, 0.5, 1.5, 1e3, 1e9, -1.0])))
            elif kind == "delete":
                del node[last]
            elif isinstance(node, dict):
                node[draw(text)] = draw(values)
        except (KeyError, IndexError, TypeError):
            pass
    if draw(st.booleans()) and isinstance(data.get("simulation"), dict):
        data["simulation"]["method"] = draw(st.sampled_from(["auto", "scipy", "rk4"]))
    body = to_toml(data)
    encoding = draw(st.sampled_from(["utf-8"] * 6 + ["utf-8-sig", "utf-16", "latin-1", "garbage"]))
    if encoding == "garbage":
        return body.encode() + draw(st.binary(min_size=1, max_size=40))
    try:
        return body.encode(encoding)
    except UnicodeEncodeError:
        return body.encode("utf-8")


# -- the checks ----------------------------------------------------------------------------

def strict_json(path: Path):
    def bad(name):
        raise AssertionError(f"{path.name} holds {name}: not strict JSON")
    return json.loads(path.read_text(encoding="utf-8"), parse_constant=bad)


RUN_SET = {"summary.json", "trajectory.csv", ".armnav-outputs.json"}


def check_outcome(code, err, out: Path):
    assert code in (0, 1, 2), (code, err)
    assert "Traceback" not in err, err
    if code == 2:
        lines = [line for line in err.splitlines() if not line.startswith("armnav: warning:")]
        assert len(lines) == 1 and lines[0].startswith("armnav: error: "), err
        assert not out.exists(), sorted(p.name for p in out.iterdir())
    else:
        assert {p.name for p in out.iterdir()} == RUN_SET, sorted(p.name for p in out.iterdir())
        s = strict_json(out / "summary.json")
        assert s["status"] in ("reached", "stalled", "timeout", "failed")
        assert (code == 0) == (s["status"] == "reached")
        strict_json(out / ".armnav-outputs.json")


@pytest.fixture(scope="module", autouse=True)
def _watchdog():
    faulthandler.dump_traceback_later(600, exit=True)   # a hang fails loudly instead of stalling CI
    yield
    faulthandler.cancel_dump_traceback_later()


@settings(max_examples=EXAMPLES, **COMMON)
@given(raw=mutated(), t_final=st.sampled_from([None, "0.05", "0.3"]))
@pytest.mark.slow
def test_loader_and_cli_in_process(tmp_path_factory, raw, t_final):
    folder = tmp_path_factory.mktemp("fz")
    p = folder / "s.toml"
    p.write_bytes(raw)
    try:
        armnav.load_scenario(p)
    except armnav.ScenarioError as exc:
        assert "\n" not in str(exc) and len(str(exc)) < 2000
    out = folder / "out"
    argv = ["run", str(p), "--out", str(out), "--no-plots", "--no-progress"]
    if t_final is not None:
        argv += ["--t-final", t_final]
    err, std = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
        code = main(argv)
    event(f"exit {code}")
    check_outcome(code, err.getvalue(), out)


@settings(max_examples=PROCESS_EXAMPLES, **COMMON)
@given(raw=mutated())
@pytest.mark.process
@pytest.mark.slow
def test_cli_as_a_real_process(tmp_path_factory, raw):
    folder = tmp_path_factory.mktemp("fzp")
    p = folder / "s.toml"
    p.write_bytes(raw)
    out = folder / "out"
    r = subprocess.run([sys.executable, "-m", "armnav", "run", str(p), "--out", str(out), "--no-plots",
                        "--t-final", "0.05"], capture_output=True, text=True, timeout=300,
                       env={**os.environ, "CI": "1"})
    check_outcome(r.returncode, r.stderr, out)


# -- [sweep] and [tune] tables -------------------------------------------------------------

SWEEP_KEYS = ["samples", "seed", "vary", "angle_inset", "landmark_jitter", "ranges"]
TUNE_KEYS = ["trials", "seed", "poses", "eval_poses", "min_margin", "angle_inset", "t_final", "study", "ranges"]
NAMES = ["initial_angles", "landmarks", "target", "xi", "gain", "tau", "eta", "eta_1", "eta_target", "nope"]
range_values = st.one_of(values, st.lists(st.one_of(odd_numbers, st.floats(1e-6, 1.0)), min_size=2, max_size=2),
                         st.tuples(st.floats(1e-6, 0.1), st.floats(0.1, 1.0)).map(lambda t: [t[0], t[1], "log"]))
sweep_tables = st.fixed_dictionaries({}, optional={
    "samples": st.one_of(st.integers(-2, 3), odd_numbers, values), "seed": st.one_of(st.integers(-1, 9), values),
    "vary": st.one_of(st.lists(st.sampled_from(NAMES), min_size=1, max_size=3), values),
    "angle_inset": st.one_of(odd_numbers, st.floats(0, 0.5)), "landmark_jitter": st.one_of(odd_numbers, st.floats(0, 3)),
    "ranges": st.dictionaries(st.sampled_from(NAMES), range_values, max_size=3), "extra": values})
tune_tables = st.fixed_dictionaries({}, optional={
    "trials": st.one_of(st.integers(-1, 3), values), "poses": st.one_of(st.integers(-1, 3), odd_numbers),
    "eval_poses": st.one_of(st.integers(-1, 3), odd_numbers), "min_margin": st.one_of(odd_numbers, st.floats(0, 0.1)),
    "angle_inset": st.one_of(odd_numbers, st.floats(0, 0.5)), "t_final": st.one_of(odd_numbers, values),
    "study": st.one_of(text, values), "ranges": st.dictionaries(st.sampled_from(NAMES), range_values, max_size=3)})


@pytest.mark.slow
@settings(max_examples=EXAMPLES, **COMMON)
@given(sweep_table=sweep_tables, tune_table=tune_tables, run_it=st.booleans())
def test_sweep_and_tune_tables(tmp_path_factory, sweep_table, tune_table, run_it):
    from armnav.scenario.sampling import SweepSpec, iter_draws
    from armnav.studies.tune import TuneSpec
    sc = armnav.paper_example(t_final=0.05, stop_on_stall=True)
    try:   # the parsers: a spec or a ScenarioError, nothing else
        spec = SweepSpec.from_table(sweep_table).with_overrides(samples=2)
        next(iter_draws(sc, spec))
    except armnav.ScenarioError as exc:
        assert "\n" not in str(exc) and len(str(exc)) < 2000
    try:
        TuneSpec.from_table(tune_table).space(sc)
    except armnav.ScenarioError as exc:
        assert "\n" not in str(exc) and len(str(exc)) < 2000
    if not run_it:
        return
    folder = tmp_path_factory.mktemp("fzs")
    p = folder / "s.toml"
    p.write_text(to_toml({**json.loads(json.dumps(BASE)), "sweep": sweep_table}))
    out = folder / "out"
    err, std = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
        code = main(["sweep", str(p), "--samples", "2", "--workers", "1", "--no-plots", "--t-final", "0.05",
                     "--out", str(out)])
    event(f"sweep exit {code}")
    assert code in (0, 1, 2) and "Traceback" not in err.getvalue(), err.getvalue()
    if code == 2:
        assert not out.exists()
    else:
        assert {q.name for q in out.iterdir()} == {"summary.json", "sweep.csv", ".armnav-outputs.json"}
        assert strict_json(out / "summary.json")["complete"] is True
