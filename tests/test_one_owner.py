"""One owner per rule: where a test can see a second copy of a rule, it fails.

Read with ``ast`` (nothing is imported), over every module of ``src/armnav``.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "armnav"


def sources():
    for path in sorted(SRC.rglob("*.py")):
        yield path.relative_to(SRC).as_posix(), ast.parse(path.read_text(), str(path))


def imported(tree) -> set[str]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            out.add(node.module)
    return out


def test_process_pools_children_and_wall_clock_alarms_live_in_executor():
    """simulate_many, sweep, tune, plan and the viewer's worker all go through executor.py."""
    owned = ("multiprocessing", "concurrent.futures", "subprocess", "distributed")
    bad = []
    for name, tree in sources():
        if name == "executor.py":
            continue
        for mod in imported(tree):
            if any(mod == o or mod.startswith(o + ".") for o in owned):
                bad.append(f"{name} imports {mod}")
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr in ("setitimer", "alarm", "fork"):
                bad.append(f"{name} calls {node.attr} (line {node.lineno})")
    assert not bad, "process pools, child processes and wall-clock alarms are executor.py's:\n" + "\n".join(bad)


# a scalar number rule, as its message words it
NUMBER_RULES = ("must be a number", "must be a finite number", "must be finite,", "must be > 0, got",
                "must be >= 0, got", "must be an integer")
# number messages that are not a field check: (module, words), each with its reason
NOT_A_FIELD_CHECK = {
    ("controller.py", "`t` must be a finite number or None"),   # Controller's call argument (None allowed)
    ("controller.py", "`phi` must be finite"),                  # arrays, checked whole
    ("result.py", "times must be a number or a 1-D list"),
    ("simulate.py", "`t_eval` must be finite"),
}


def _message_text(node) -> str:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):
        return "".join(v.value if isinstance(v, ast.Constant) else "{}" for v in node.values)
    return ""


def test_number_validators_live_in_checks():
    """A number check raised outside checks.py is a second owner of its rule: call checks.py."""
    bad = []
    for name, tree in sources():
        if name == "checks.py":
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call) and node.exc.args:
                text = _message_text(node.exc.args[0])
                if any(rule in text for rule in NUMBER_RULES) and not any(
                        name == m and words in text for m, words in NOT_A_FIELD_CHECK):
                    bad.append(f"{name}:{node.lineno}: {text[:80]}")
    assert not bad, "number checks outside checks.py:\n" + "\n".join(bad)
