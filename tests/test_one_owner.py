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
