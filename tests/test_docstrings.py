"""The public API (everything in ``armnav.__all__``) has numpydoc docstrings: each parameter with
its type and meaning, Returns for functions, and an example that runs here as a doctest."""

import dataclasses
import doctest
import enum
import inspect

import pytest

import armnav

PUBLIC = [(name, getattr(armnav, name)) for name in armnav.__all__]

pytestmark = pytest.mark.docs


def _sections(obj) -> dict:
    from griffe import Docstring, Parser
    out = {}
    doc = Docstring(inspect.getdoc(obj) or "")
    try:
        sections = doc.parse(Parser.numpy, warnings=False)    # no parent object here: no type warnings
    except TypeError:                                          # a griffe without that option
        sections = doc.parse(Parser.numpy)
    for s in sections:
        out.setdefault(s.kind.value, []).append(s.value)
    return out


def _documented(sections, *kinds) -> dict:
    return {p.name.lstrip("*"): p for kind in kinds for block in sections.get(kind, []) for p in block}


def _parameters(obj) -> list[tuple[str, bool]]:
    """(name, needs a type): **kwargs are documented without one, as numpydoc does."""
    if isinstance(obj, type) and dataclasses.is_dataclass(obj):
        return [(f.name, True) for f in dataclasses.fields(obj) if f.init]
    sig = inspect.signature(obj)
    return [(name, p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)) for name, p in sig.parameters.items()
            if name not in ("self", "cls")]


@pytest.mark.parametrize("name,obj", PUBLIC, ids=[n for n, _ in PUBLIC])
def test_docstring_lists_every_parameter(name, obj):
    s = _sections(obj)
    assert s.get("text"), f"{name}: no summary line"
    if inspect.ismodule(obj) or isinstance(obj, type) and issubclass(obj, (BaseException, enum.Enum)):
        params = []            # a module; exceptions and enums are not built from documented arguments
    else:
        params = _parameters(obj)
    documented = _documented(s, "parameters", "other parameters", "attributes")
    for p, typed in params:
        assert p in documented, f"{name}: parameter `{p}` is not in its docstring's Parameters"
        assert documented[p].annotation or not typed, f"{name}: parameter `{p}` has no type"
        assert documented[p].description.strip(), f"{name}: parameter `{p}` has no description"
    if callable(obj) and not isinstance(obj, type):
        assert "returns" in s, f"{name}: no Returns section"


@pytest.mark.parametrize("name,obj", PUBLIC, ids=[n for n, _ in PUBLIC])
def test_docstring_example_runs(name, obj):
    tests = [t for t in doctest.DocTestFinder(recurse=False).find(obj, name, globs={"armnav": armnav})
             if t.examples]
    assert tests, f"{name}: its docstring has no Examples with a doctest (>>> ...)"
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for t in tests:
        runner.run(t)
    assert runner.failures == 0, f"{name}: its doctest failed (see the output above)"


def _public_methods():
    for name, cls in PUBLIC:
        if not isinstance(cls, type) or issubclass(cls, (BaseException, enum.Enum)):
            continue
        for attr, member in vars(cls).items():
            func = member.__func__ if isinstance(member, (classmethod, staticmethod)) else member
            if attr.startswith("_") or not inspect.isfunction(func):
                continue
            yield f"{name}.{attr}", func


METHODS = list(_public_methods())


@pytest.mark.parametrize("name,func", METHODS, ids=[n for n, _ in METHODS])
def test_method_docstring_lists_every_parameter(name, func):
    s = _sections(func)
    assert s.get("text"), f"{name}: no docstring"
    documented = _documented(s, "parameters", "other parameters")
    for p, typed in _parameters(func):
        assert p in documented, f"{name}: parameter `{p}` is not in its docstring's Parameters"
        assert documented[p].annotation or not typed, f"{name}: parameter `{p}` has no type"
