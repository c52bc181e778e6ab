"""One owner per rule: where a test can see a second copy of a rule, it fails.

Read with ``ast`` (nothing is imported), over every module of ``src/armnav``.
"""

from __future__ import annotations

import ast
import re
import textwrap
from functools import lru_cache
from pathlib import Path

import pytest

from conftest import parsed, walk

SRC = Path(__file__).resolve().parents[1] / "src" / "armnav"


def sources():
    return _parsed()


@lru_cache(maxsize=1)
def _parsed() -> tuple:
    """(name, tree) of every module, parsed once for all the tests here (they only read them)."""
    return tuple((path.relative_to(SRC).as_posix(), parsed(path))
                 for path in sorted(SRC.rglob("*.py")))


def found(detector) -> list[str]:
    """What ``detector(name, tree)`` flags over every module of src/armnav."""
    return [line for name, tree in sources() for line in detector(name, tree)]


def imported(tree) -> set[str]:
    out = set()
    for node in walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            out.add(node.module)
    return out


def find_processes(name, tree) -> list[str]:
    """Imports of a process pool or child processes, calls of a wall-clock alarm or fork."""
    owned = ("multiprocessing", "concurrent.futures", "subprocess", "distributed")
    if name == "studies/executor.py":
        return []
    bad = []
    for mod in imported(tree):
        if any(mod == o or mod.startswith(o + ".") for o in owned):
            bad.append(f"{name} imports {mod}")
    for node in walk(tree):
        if isinstance(node, ast.Attribute) and node.attr in ("setitimer", "alarm", "fork"):
            bad.append(f"{name} calls {node.attr} (line {node.lineno})")
    return bad


def test_process_pools_children_and_wall_clock_alarms_live_in_executor():
    """simulate_many, sweep, tune, plan and the viewer's worker all go through executor.py."""
    bad = found(find_processes)
    assert not bad, "process pools, child processes and wall-clock alarms are executor.py's:\n" + "\n".join(bad)


# a scalar number rule, as its message words it
NUMBER_RULES = ("must be a number", "must be a finite number", "must be finite,", "must be > 0, got",
                "must be >= 0, got", "must be an integer")
# number messages that are not a field check: (module, words), each with its reason
NOT_A_FIELD_CHECK = {
    ("run/controller.py", "`t` must be a finite number or None"),   # Controller's call argument (None allowed)
    ("run/controller.py", "`phi` must be finite"),                  # arrays, checked whole
    ("run/result.py", "times must be a number or a 1-D list"),
    ("run/options.py", "`t_eval` must be finite"),
}


def _message_text(node) -> str:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):
        return "".join(v.value if isinstance(v, ast.Constant) else "{}" for v in node.values)
    return ""


def find_number_messages(name, tree) -> list[str]:
    """A raise whose message words a scalar number rule (outside checks.py)."""
    if name == "support/checks.py":
        return []
    bad = []
    for node in walk(tree):
        if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call) and node.exc.args:
            text = _message_text(node.exc.args[0])
            if any(rule in text for rule in NUMBER_RULES) and not any(
                    name == m and words in text for m, words in NOT_A_FIELD_CHECK):
                bad.append(f"{name}:{node.lineno}: {text[:80]}")
    return bad


def test_number_validators_live_in_checks():
    """A number check raised outside checks.py is a second owner of its rule: call checks.py."""
    bad = found(find_number_messages)
    assert not bad, "number checks outside checks.py:\n" + "\n".join(bad)


def find_joint_box(name, tree) -> list[str]:
    """pi - theta (or pi - link1_limit) outside the joint box's owners."""
    allowed = {"scenario/schema.py", "terms/joint_limits.py", "joints/revolute.py"}   # the revolute joint's own box
    if name in allowed:
        return []
    return [f"{name}:{node.lineno}: {ast.unparse(node)}" for node in walk(tree)
            if (isinstance(node, ast.BinOp) and isinstance(node.op, ast.Sub)
                and ast.unparse(node.left) in ("math.pi", "np.pi", "pi")
                and any(w in ast.unparse(node.right) for w in ("theta", "link1_limit")))]


def test_the_joint_box_is_computed_once():
    """[theta, pi - theta] x [-phimax_i, phimax_i] is armnav.scenario.schema.joint_box; the margins of
    terms/joint_limits.py and the scenario's own check of its initial angles say it as S_k."""
    bad = found(find_joint_box)
    assert not bad, "the joint box written again (call armnav.scenario.schema.joint_box):\n" + "\n".join(bad)


def _strings(tree):
    """(line, text) of every string literal and f-string that is not a docstring."""
    docs = set()
    for node in walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                docs.add(id(first.value))
    for node in walk(tree):
        if isinstance(node, ast.JoinedStr):
            docs.update(id(v) for v in node.values)
            yield node.lineno, _message_text(node)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            yield node.lineno, node.value


def _calls(node, name: str) -> bool:
    return isinstance(node, ast.Call) and ast.unparse(node.func).split(".")[-1] == name


def find_disk_gap(name, tree) -> list[str]:
    """A hypot on either side of a subtraction, outside disk_gap's owners."""
    allowed = {"core/switching.py", "integrators/_rodas_kernel.py", "terms/compose.py"}
    if name in allowed:
        return []
    return [f"{name}:{node.lineno}: {ast.unparse(node)}" for node in walk(tree)
            if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Sub) and (
                _calls(node.left, "hypot") or _calls(node.right, "hypot")
                or (_calls(node.left, "float") and _calls(node.left.args[0], "hypot")))]


def test_the_disk_gap_is_written_once():
    """sign * (|X - c| - r) is armnav.core.switching.disk_gap: a hypot on either side of a
    subtraction elsewhere is a second copy (the compiled kernel's numba twin aside)."""
    bad = found(find_disk_gap)
    assert not bad, "a disk gap written again (call armnav.core.switching.disk_gap):\n" + "\n".join(bad)


def find_speed_factor(name, tree) -> list[str]:
    """vmax / ... outside the speed factor's owners."""
    allowed = {"core/speed_limit.py", "terms/compose.py", "integrators/_rodas_kernel.py"}
    if name in allowed:
        return []
    return [f"{name}:{node.lineno}: {ast.unparse(node)}" for node in walk(tree)
            if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div) and "vmax" in ast.unparse(node.left)]


def test_the_speed_factor_is_written_once():
    """min(1, vmax / max|v|) is armnav.core.speed_limit.speed_scales (numba twin: terms/compose.py)."""
    bad = found(find_speed_factor)
    assert not bad, "the speed factor written again (call armnav.core.speed_limit):\n" + "\n".join(bad)


MARGIN_NAME = re.compile(r"S_(\{[^}]*\}|\d+) = ")


def find_margin_names(name, tree) -> list[str]:
    """"S_k = " in a string (not a docstring) outside terms/joint_limits.py."""
    if name == "terms/joint_limits.py":
        return []
    return [f"{name}:{line}: {text[:60]}" for line, text in _strings(tree) if MARGIN_NAME.search(text)]


def test_margin_names_come_from_one_table():
    """"S_k = ..." in a message is armnav.terms.joint_limits.margin_name's."""
    bad = found(find_margin_names)
    assert not bad, "margin names written outside terms/joint_limits.margin_name:\n" + "\n".join(bad)


def test_domain_kept_uses_the_margins_the_integrator_enforces():
    """Result.margin / min_margin / domain_kept are the smoothed margins of
    terms/joint_limits.py (what the barrier and the integrator's domain check see), not |phi|."""
    import dataclasses
    import warnings

    import numpy as np

    import armnav
    from armnav.run.model import Model
    from armnav.run.outcome import failed_result
    from armnav.terms.joint_limits import SOFT_ABS, margins_min_many, pack

    sc = armnav.paper_example()
    phi = [np.pi / 2] + [1e-9] * 5          # |phi_i| = 1e-9: soft_abs differs from it by ~6e-10
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", armnav.OrderingWarning)   # new angles, same landmarks
        sc = sc.replace(arm=dataclasses.replace(sc.arm, initial_angles=tuple(phi), joint_max=0.1))
    model = Model.from_scenario(sc)
    enforced = margins_min_many(np.array([phi]), pack(model))[0]
    exact = 0.1 - 1e-9
    assert abs(enforced - exact) > 1e-10 and SOFT_ABS > 0   # the two definitions do differ here
    res = failed_result(sc, "compiled", "for the test")
    assert res.margin[0] == enforced and res.min_margin == enforced


def _isinstance_of(node, words):
    return (isinstance(node, ast.Call) and ast.unparse(node.func) == "isinstance" and len(node.args) == 2
            and any(w in ast.unparse(node.args[1]) for w in words))


def find_number_checks_by_hand(name, tree) -> list[str]:
    """A condition with isinstance(x, bool) beside isinstance(x, (int, float))."""
    allowed = {"support/checks.py", "run/controller.py"}
    if name in allowed:
        return []
    bad = []
    for node in walk(tree):
        if isinstance(node, ast.BoolOp):
            parts = list(ast.walk(node))
            if any(_isinstance_of(p, ("bool",)) for p in parts) and any(
                    _isinstance_of(p, ("int", "float")) for p in parts):
                bad.append(f"{name}:{node.lineno}: {ast.unparse(node)[:80]}")
    return bad


def test_no_number_check_by_hand_outside_checks():
    """A condition that refuses a bool posing as a number (``isinstance(x, bool)`` beside
    ``isinstance(x, (int, float))``) is a number validator: it belongs in checks.py (the
    Controller's call arguments aside)."""
    bad = found(find_number_checks_by_hand)
    assert not bad, "number checks by hand outside checks.py:\n" + "\n".join(bad)


OUTCOME_OPENINGS = ("reached the target", "stalled in mode", "timeout: still moving", "the integrator failed",
                    "out of wall-clock time", "the physics simulation diverged", "the physical arm left")


def find_outcome_sentences(name, tree) -> list[str]:
    """A string opening like one of status.MESSAGES' templates outside status.py (tune's report
    says what counts as a success, which is not an outcome sentence)."""
    if name == "support/status.py":
        return []
    return [f"{name}:{line}: {text[:60]}" for line, text in _strings(tree)
            if text.startswith(OUTCOME_OPENINGS) and "with min margin" not in text]


def test_outcome_sentences_live_in_status():
    """What a status means is worded once, in status.MESSAGES: a sentence that opens like one
    of its templates elsewhere is a second owner."""
    bad = found(find_outcome_sentences)
    assert not bad, "outcome sentences outside status.MESSAGES:\n" + "\n".join(bad)


# -- positive controls: each detector above flags a second copy written the way it looks for ----

_SYNTHETIC: list = []   # kept alive: conftest.walk caches by id(), which a freed tree would hand on


def _tree(source: str) -> ast.Module:
    tree = ast.parse(textwrap.dedent(source))
    _SYNTHETIC.append(tree)
    return tree


# (detector, the module it pretends to be, source, whether the detector must flag it)
CONTROLS = [
    (find_processes, "cli/commands.py", "import subprocess", True),
    (find_processes, "studies/sweep.py", "from concurrent.futures import ProcessPoolExecutor", True),
    (find_processes, "studies/planner.py", "import multiprocessing.pool", True),
    (find_processes, "viewer/worker.py", "signal.setitimer(signal.ITIMER_REAL, 1.0)", True),
    (find_processes, "studies/batch.py", "pid = os.fork()", True),
    (find_processes, "studies/executor.py", "import subprocess\npid = os.fork()", False),
    (find_processes, "cli/commands.py", "import signal\nsignal.signal(signal.SIGINT, f)", False),
    (find_number_messages, "scenario/schema.py", 'raise ScenarioError(f"`{name}` must be > 0, got {v}")', True),
    (find_number_messages, "studies/tune.py", 'raise ValueError("`trials` must be an integer, got 2.5")', True),
    (find_number_messages, "support/checks.py", 'raise ScenarioError(f"`{name}` must be > 0, got {v}")', False),
    (find_number_messages, "run/controller.py", 'raise TypeError(f"`t` must be a finite number or None, got {t}")', False),
    (find_number_messages, "scenario/schema.py", 'raise ScenarioError("`arm.base` must have 2 entries")', False),
    (find_joint_box, "scenario/sampling.py", "hi = math.pi - theta", True),
    (find_joint_box, "present/export.py", "upper = np.pi - arm.link1_limit", True),
    (find_joint_box, "scenario/schema.py", "hi = math.pi - theta", False),
    (find_joint_box, "scenario/sampling.py", "x = math.pi - phi", False),
    (find_disk_gap, "studies/planner.py", "gap = np.hypot(*(x - c)) - r", True),
    (find_disk_gap, "studies/sweep.py", "gap = float(np.hypot(dx, dy)) - radius", True),
    (find_disk_gap, "run/outcome.py", "inside = r - math.hypot(a, b)", True),
    (find_disk_gap, "core/switching.py", "gap = np.hypot(*(x - c)) - r", False),
    (find_disk_gap, "studies/planner.py", "far = np.hypot(a, b) + r", False),
    (find_speed_factor, "run/controller.py", "s = min(1.0, vmax / np.max(np.abs(v)))", True),
    (find_speed_factor, "core/speed_limit.py", "s = min(1.0, vmax / np.max(np.abs(v)))", False),
    (find_speed_factor, "run/controller.py", "ratio = v / vmax", False),
    (find_margin_names, "core/closed_loop.py", 'msg = f"joint {j} breaks S_{k + 1} = phimax - |phi|"', True),
    (find_margin_names, "run/outcome.py", 'name = "S_3 = phimax_2 - |phi_2|"', True),
    (find_margin_names, "terms/joint_limits.py", 'name = "S_3 = phimax_2 - |phi_2|"', False),
    (find_margin_names, "run/outcome.py", 'def f():\n    """S_3 = phimax_2 - |phi_2| in a docstring."""', False),
    (find_number_checks_by_hand, "scenario/loading.py",
     "if isinstance(x, bool) or not isinstance(x, (int, float)):\n    raise TypeError(x)", True),
    (find_number_checks_by_hand, "support/checks.py",
     "if isinstance(x, bool) or not isinstance(x, (int, float)):\n    raise TypeError(x)", False),
    (find_number_checks_by_hand, "scenario/loading.py", "if isinstance(x, bool) or x is None:\n    pass", False),
    (find_outcome_sentences, "run/driver.py", 'message = "reached the target at t = 1"', True),
    (find_outcome_sentences, "physics/run.py", 'why = f"the physics simulation diverged at t = {t}"', True),
    (find_outcome_sentences, "support/status.py", 'message = "reached the target at t = 1"', False),
    (find_outcome_sentences, "studies/tune.py", 'note = "reached the target with min margin > 0"', False),
]


@pytest.mark.parametrize("detector, name, source, flagged", CONTROLS,
                         ids=[f"{d.__name__}-{n}-{'flags' if f else 'passes'}" for d, n, _, f in CONTROLS])
def test_each_detector_fires_on_a_second_copy(detector, name, source, flagged):
    """Each detector flags a synthetic second copy of its rule, and lets its owner module and a
    look-alike that is not the rule pass: a detector that never fires would pass any tree."""
    hits = detector(name, _tree(source))
    assert bool(hits) == flagged, hits
    if flagged:
        assert all(hit.startswith(name) for hit in hits), hits   # the message names the module


def test_every_detector_has_a_positive_control():
    detectors = {v for k, v in globals().items() if k.startswith("find_") and callable(v)}
    assert detectors == {d for d, _, _, f in CONTROLS if f}
