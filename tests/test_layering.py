"""The import graph of armnav has layers and no cycle, counting imports inside functions.

Every module of ``src/armnav`` is parsed with ``ast`` (nothing is imported), every
``import``/``from ... import`` of an armnav module is an edge, at module level or inside a
function alike. The layers below are the architecture, lowest first: a module may import its
own layer or a lower one, never a higher one, and the whole graph has no cycle. A new module
must be given a layer here, which is the point: where it sits is a decision, not an accident.

The one kind of upward edge allowed is a *hand-off* (:data:`HANDOFFS`): the record's thin
``Result.plot_*``/``animate``/``write_trajectory`` methods import their presentation module
inside the method (python-control's ``response.plot()``). Hand-offs count for the cycle
check, so the presentation modules can never import the driver back.

A submodule's implicit import of its parent package (Python runs ``armnav/__init__.py``
first) is not an edge; an explicit ``from . import X`` of the package is.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from conftest import parsed, walk

SRC = Path(__file__).resolve().parents[1] / "src" / "armnav"

# lowest first: a layer is a set of folders of src/armnav, and a module's layer is its folder's
# (``""`` stands for the modules at the top: the public API, ``python -m armnav``, the warm-up)
LAYERS: list[tuple[str, list[str]]] = [
    ("support", ["support"]),
    ("math", ["core", "joints", "terms"]),
    ("integrators", ["integrators"]),
    ("scenario", ["scenario"]),
    ("run", ["run"]),
    ("present", ["present"]),
    ("studies", ["studies"]),
    ("applications", ["viewer", "physics", "comparison", "cli", ""]),
]
FOLDERS = {f for _, folders in LAYERS for f in folders if f}
TOP_LEVEL = {"armnav", "armnav.__main__", "armnav.warmup"}

# (importer, imported): function-local upward imports that hand a record over to its presentation
HANDOFFS = {("armnav.run.result", "armnav.present.figures"), ("armnav.run.result", "armnav.present.animation"),
            ("armnav.run.result", "armnav.present.export"),
            ("armnav.run.arms_result", "armnav.present.figures"), ("armnav.run.arms_result", "armnav.present.animation"),
            ("armnav.run.arms_result", "armnav.present.export")}


def modules() -> dict[str, Path]:
    out = {}
    for path in sorted(SRC.rglob("*.py")):
        parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imports(name: str, path: Path, known) -> list[tuple[str, int, bool]]:
    """(imported armnav module, line, inside a function) for every import in the file."""
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    tree = parsed(path)
    local = set()
    for fn in walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            local.update(id(n) for n in walk(fn))
    out = []

    def add(target, node):
        while target not in known and "." in target:   # an attribute imported from a module
            target = target.rsplit(".", 1)[0]
        if target in known and target != name:
            out.append((target, node.lineno, id(node) in local))

    for node in walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name == "armnav" or a.name.startswith("armnav."):
                    add(a.name, node)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target != "armnav" and not target.startswith("armnav."):
                continue
            for a in node.names:   # `from . import figures` imports the module armnav.present.figures
                sub = f"{target}.{a.name}"
                add(sub if sub in known else target, node)
    return out


def folder_of(name: str) -> str:
    """The folder of src/armnav that holds module ``name`` (``""`` at the top)."""
    parts = name.split(".")
    if len(parts) >= 3 or (len(parts) == 2 and parts[1] in FOLDERS):
        return parts[1]
    return ""


def layer_of(name: str) -> int:
    folder = folder_of(name)
    if folder == "" and name not in TOP_LEVEL:
        raise KeyError(name)
    for i, (_, folders) in enumerate(LAYERS):
        if folder in folders:
            return i
    raise KeyError(name)


@pytest.fixture(scope="module")
def graph():
    known = modules()
    return {name: imports(name, path, known) for name, path in known.items()}


def test_every_module_has_a_layer(graph):
    missing = []
    for name in graph:
        try:
            layer_of(name)
        except KeyError:
            missing.append(name)
    assert not missing, ("put these modules in a folder of a layer, or give their folder a layer in "
                         f"tests/test_layering.py: {missing}")


def test_every_folder_is_a_layer():
    """The folders are the layers: a new folder must be placed in LAYERS, and nothing but the
    public API, ``__main__`` and the warm-up sits at the top."""
    folders = {p.parent.name for p in SRC.glob("*/__init__.py")}
    assert folders == FOLDERS, f"folders without a layer: {folders - FOLDERS}; layers without a folder: {FOLDERS - folders}"
    top = {"armnav" if p.stem == "__init__" else f"armnav.{p.stem}" for p in SRC.glob("*.py")}
    assert top == TOP_LEVEL, f"modules at the top of src/armnav that belong in a folder: {sorted(top - TOP_LEVEL)}"


def test_the_graph_sees_function_local_imports(graph):
    # the parser is what the other tests rely on: a known lazy import must be in it
    assert ("armnav.present.figures", True) in {(t, local) for t, _, local in graph["armnav.run.result"]}
    assert "armnav.run.result" in {t for t, _, _ in graph["armnav.run.driver"]}


def test_no_upward_import(graph):
    bad = []
    for name, edges in graph.items():
        for target, line, local in edges:
            if layer_of(target) <= layer_of(name):
                continue
            if (name, target) in HANDOFFS and local:
                continue
            bad.append(f"{name} (layer {LAYERS[layer_of(name)][0]!r}, line {line}) imports {target} "
                       f"(layer {LAYERS[layer_of(target)][0]!r})")
    assert not bad, "imports from a lower layer to a higher one:\n" + "\n".join(bad)


def cycles(edges: dict[str, list[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in list(edges):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycle(graph):
    edges = {name: sorted({t for t, _, _ in es}) for name, es in graph.items()}
    found = cycles(edges)
    assert not found, f"import cycles (counting imports inside functions): {found}"


def test_a_cycle_or_an_upward_import_would_be_seen(tmp_path):
    """The checks can fail: a module that imports a higher layer inside a function is found."""
    pkg = tmp_path / "armnav"
    for folder in ("core", "run"):
        (pkg / folder).mkdir(parents=True)
        (pkg / folder / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "core" / "kinematics.py").write_text("def f():\n    from ..run.driver import simulate\n")
    (pkg / "run" / "driver.py").write_text("from ..core.kinematics import f\n")
    known = {"armnav": pkg / "__init__.py", "armnav.core": pkg / "core" / "__init__.py",
             "armnav.run": pkg / "run" / "__init__.py",
             "armnav.core.kinematics": pkg / "core" / "kinematics.py", "armnav.run.driver": pkg / "run" / "driver.py"}
    edges = imports("armnav.core.kinematics", known["armnav.core.kinematics"], known)
    assert edges == [("armnav.run.driver", 2, True)]
    assert layer_of("armnav.run.driver") > layer_of("armnav.core.kinematics")
    graph = {"armnav.core.kinematics": ["armnav.run.driver"], "armnav.run.driver": ["armnav.core.kinematics"]}
    assert cycles(graph) == [["armnav.core.kinematics", "armnav.run.driver"]]
    assert cycles({"a": ["b"], "b": ["c"], "c": []}) == []
    with pytest.raises(KeyError):
        layer_of("armnav.nowhere.module")   # a folder with no layer
    with pytest.raises(KeyError):
        layer_of("armnav.loose")            # a module at the top that belongs in a folder


def top_level_names(path: Path) -> set[str]:
    """What ``from module import name`` can find in a module without running it: its
    top-level functions, classes, assignments and imports (a ``try``/``if`` at top level too)."""
    tree = parsed(path)
    names = set()

    def visit(body):
        for node in body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                names.add(node.name)
            elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                for t in targets:
                    names.update(n.id for n in ast.walk(t) if isinstance(n, ast.Name))
            elif isinstance(node, (ast.Import, ast.ImportFrom)):
                names.update((a.asname or a.name).split(".")[0] for a in node.names)
            elif isinstance(node, (ast.If, ast.Try, ast.With)):
                for part in ("body", "orelse", "finalbody"):
                    visit(getattr(node, part, []))
                for h in getattr(node, "handlers", []):
                    visit(h.body)
    visit(tree.body)
    return names


def test_every_imported_name_exists(graph):
    """``from armnav.x import name``, inside a function too, names something armnav.x defines:
    a function-local import of a name that moved fails only when that function runs."""
    known = modules()
    defined = {name: top_level_names(path) for name, path in known.items()}
    bad = []
    for name, path in known.items():
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        for node in walk(parsed(path)):
            if not isinstance(node, ast.ImportFrom):
                continue
            if node.level:
                base = package[:len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target not in known:
                continue
            for a in node.names:
                if a.name != "*" and f"{target}.{a.name}" not in known and a.name not in defined[target]:
                    bad.append(f"{name}:{node.lineno} imports {a.name!r} from {target}, which does not define it")
    assert not bad, "\n".join(bad)
