"""The README's two set-up commands stay true (CI runs the test one exactly as written), and
every TOML example in the README and the docs pages is a valid scenario or table."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.docs


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1]
    assert ci == 'pip install -e ".[test]" && python -m pytest -q'
    assert f"```sh\n{ci}\n```" in readme
    assert "```sh\npip install . && armnav run\n```" in readme


def _toml_blocks(text):
    import re
    return re.findall(r"```toml\n(.*?)```", text, flags=re.S)


def _table_class(spec):
    def load():
        import importlib
        module, _, name = spec.partition(":")
        return getattr(importlib.import_module(module), name)
    return load


# the optional tables a scenario file may carry for other commands, and the class that reads each
EXTRA_TABLES = {"sweep": _table_class("armnav.scenario.sampling:SweepSpec"), "tune": _table_class("armnav.studies.tune:TuneSpec"),
                "physics": _table_class("armnav.scenario.physics_table:PhysicsSpec")}


def _pages():
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_toml_examples_are_valid():
    """Each TOML block is a scenario (it has [arm]), or tables that extend the scenario before it
    on the page (the paper's example when there is none)."""
    import tomllib
    import warnings

    import armnav
    from armnav.scenario.sampling import SweepSpec
    checked = set()
    for page in _pages():
        scenario = armnav.paper_example()
        for block in _toml_blocks(page.read_text()):
            tables = tomllib.loads(block)
            if "arm" in tables or "arms" in tables:   # one arm, or several ([[arms]])
                with warnings.catch_warnings():
                    warnings.simplefilter("error")      # an example must not even warn
                    scenario = armnav.from_dict(tables)
                checked.add("scenario")
            else:
                merged = scenario.to_dict()
                for name, table in tables.items():
                    if name in EXTRA_TABLES:       # read by their own classes, below
                        continue
                    merged[name] = ([*merged.get(name, []), *table] if isinstance(table, list)
                                    else {**merged.get(name, {}), **table})
                armnav.from_dict(merged)
                if "sweep" in tables:
                    SweepSpec.from_table(tables["sweep"]).check(scenario)
                for name in set(tables) & set(EXTRA_TABLES):
                    EXTRA_TABLES[name]().from_table(tables[name])
                if "physics" in tables:                # and its defaults resolve for this arm
                    from armnav.scenario.physics_table import PhysicsSpec, resolve
                    resolve(PhysicsSpec.from_table(tables["physics"]), scenario)
                checked |= set(tables)
    # the scenario file reference shows a whole scenario, an obstacle, a speed limit, [sweep], [tune], [physics]
    assert {"scenario", "obstacles", "control", "sweep", "tune", "physics"} <= checked
    assert "arms" in {name for page in _pages() for b in _toml_blocks(page.read_text()) for name in tomllib.loads(b)}


def test_readme_links_exist():
    import re
    readme = (ROOT / "README.md").read_text()
    for target in re.findall(r"\]\(([^)#]+)\)", readme):
        if not target.startswith("http"):
            assert (ROOT / target).exists(), target


def _commands(text):
    """Every `armnav ...` command in the sh blocks and in the docstring-style indented examples."""
    import re
    import shlex
    blocks = re.findall(r"```sh\n(.*?)```", text, flags=re.S) + re.findall(r"\n    (armnav [^\n]+)", text)
    for block in blocks:
        for line in block.splitlines():
            for part in line.split("#")[0].split("&&"):
                words = shlex.split(part)
                if words[:1] == ["armnav"] and "--help" not in words:
                    yield part.strip(), words[1:]


def test_documented_commands_parse():
    """Each command shown in the README, the docs pages and the example scripts is one the parser takes."""
    from armnav.cli.commands import build_parser
    pages = _pages() + sorted((ROOT / "examples").glob("*.py"))
    seen = 0
    for page in pages:
        for line, args in _commands(page.read_text()):
            try:
                build_parser().parse_args(args)
            except SystemExit as exc:
                raise AssertionError(f"{page.name}: `{line}` does not parse (exit {exc.code})") from None
            seen += 1
    assert seen >= 10


def test_every_pointer_in_the_examples_leads_somewhere():
    """A comment such as `(docs/physics.md, "The optional ...")` names a file that exists and a
    phrase in it; `(README, "Section")` a heading of the README."""
    import re
    readme = (ROOT / "README.md").read_text()
    headings = re.findall(r"^#+ (.+)$", readme, re.M)
    found = 0
    for f in sorted((ROOT / "examples").glob("*")):
        text = "\n".join(line.split("#", 1)[1] for line in f.read_text().splitlines() if "#" in line)   # comments
        for section in re.findall(r'\(README, "([^"]+)"\)', text):
            found += 1
            assert section in headings, f"{f.name}: the README has no section {section!r}"
        for path, phrase in re.findall(r'(?<![\w/-])((?:docs|benchmarks|examples)/[\w./-]+)(?:, "([^"]+)")?', text):
            found += 1
            target = ROOT / path.rstrip(".")
            assert target.exists(), f"{f.name} points to {path}, which does not exist"
            if phrase:
                assert phrase in target.read_text(), f"{f.name}: {path} does not say {phrase!r}"
    assert found
