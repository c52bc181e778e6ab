"""The docs site builds in strict mode (any warning fails), from the code, with every example run.

CI runs only the README's test command, so this is where the docs are built in CI: the same
`mkdocs build --strict` as the README's, into a temporary folder. The build runs every
`examples/*.py` (the gallery) and generates the scenario, command-line and API references from
the code; the tests below check that the generated pages hold what the code accepts.
"""

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]   # mkdocs, mkdocs-material, mkdocstrings: the `docs` extra, in `test`

pytestmark = pytest.mark.docs


def slow_site(test):
    """The `site` fixture runs `mkdocs build` (a Python process) and the gallery (~40 s)."""
    return pytest.mark.slow(pytest.mark.process(test))


def _hook():
    spec = importlib.util.spec_from_file_location("armnav_docs_hook", ROOT / "docs" / "hooks" / "armnav_docs.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod            # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"mkdocs build --strict failed:\n{proc.stderr[-6000:]}"
    assert "WARNING" not in proc.stderr, proc.stderr
    return out


def _text(html_path: Path) -> str:
    return html_path.read_text(encoding="utf-8")


def test_readme_gives_the_docs_build_command():
    readme = (ROOT / "README.md").read_text()
    assert "mkdocs build --strict" in readme


@slow_site
def test_every_example_runs_and_has_a_gallery_page_with_its_figures(site):
    scripts = sorted((ROOT / "examples").glob("*.py"))
    assert len(scripts) >= 5
    for script in scripts:
        page = site / "gallery" / script.stem / "index.html"
        assert page.exists(), f"no gallery page for {script.name}"
        html = _text(page)
        images = re.findall(r'<img[^>]+src="([^"]+\.png)"', html)
        assert images, f"{script.name} produced no figure"
        for src in images:
            assert (page.parent / src).resolve().exists(), f"{script.name}: missing figure {src}"
        assert (site / "gallery" / f"{script.stem}.py").read_text() == script.read_text()
        assert "What it printed" in html


@slow_site
def test_getting_started_shows_the_real_outputs(site):
    import html as html_lib
    text = html_lib.unescape(re.sub(r"<[^>]+>", "", _text(site / "getting-started" / "index.html")))
    assert '"status": "reached"' in text and "status:        stalled" in text   # both rules' outputs
    assert '"switch_times": [\n    0.3209' in text  # the paper example's first switch, from the run
    for fig in ("workspace.png", "angles.png", "lyapunov.png"):
        assert (site / "gallery" / "01_paper_rules" / "reach" / fig).exists()


@slow_site
def test_scenario_reference_lists_every_key_the_loader_accepts(site):
    from armnav.scenario import parser as scenario
    hook = _hook()
    tables = {t["name"]: t for t in hook.scenario_tables()}
    assert set(tables) == scenario._TOP_REQUIRED | scenario._TOP_OPTIONAL
    html = _text(site / "scenario-file" / "index.html")
    for name, t in tables.items():
        keys = {k["key"] for k in t["keys"]}
        if name in scenario._REQUIRED:
            loader = scenario._REQUIRED[name] | scenario._OPTIONAL[name]
        else:     # [sweep], [tune], ...: read by their own class, whose KEYS its from_table checks
            assert name in hook.TABLE_CLASSES, f"table [{name}]: add its class to TABLE_CLASSES in the hook"
            loader = hook._import(hook.TABLE_CLASSES[name]).KEYS
        assert keys == set(loader), name
        for k in t["keys"]:
            assert k["meaning"], f"`{name}.{k['key']}` has no description"
            assert f"<code>{k['key']}</code>" in html, f"`{name}.{k['key']}` missing from the page"
        assert f"[{name}]" in html


def test_scenario_reference_defaults_are_the_code_defaults():
    import dataclasses

    from armnav.scenario.schema import Simulation
    rows = {k["key"]: k for t in _hook().scenario_tables() if t["name"] == "simulation" for k in t["keys"]}
    for f in dataclasses.fields(Simulation):
        if f.default is not dataclasses.MISSING:
            shown = rows[f.name]["default"]
            expect = "none" if f.default is None else ("true" if f.default is True else "false"
                                                       if f.default is False else None)
            if expect is None:
                expect = f'"{f.default}"' if isinstance(f.default, str) else repr(f.default)
            assert shown == expect, (f.name, shown, expect)
    assert rows["t_final"]["required"] and rows["t_final"]["default"] is None


def test_every_table_key_has_a_unit_or_constraint_from_numpydoc_parameters():
    """Each table class lists its keys under numpydoc Parameters with Unit: / Constraint:
    sentences (the hook has one parser); [physics], whose keys all have units, shows them all."""
    hook = _hook()
    assert not hasattr(hook, "_docstring_bullets")
    from armnav.scenario.physics_table import PhysicsSpec
    assert set(hook._docstring_params(PhysicsSpec)) == set(PhysicsSpec.KEYS)
    rows = {k["key"]: k for t in hook.scenario_tables() if t["name"] == "physics" for k in t["keys"]}
    assert set(rows) == set(PhysicsSpec.KEYS)
    for key, k in rows.items():
        assert k["type"] and k["unit"] and k["constraint"], (key, k)
        assert "Unit:" not in k["meaning"] and "Constraint:" not in k["meaning"], (key, k)
    assert rows["density"]["unit"] == "kg/m^3" and rows["timestep"]["constraint"] == "0 < timestep <= 0.1"


@slow_site
def test_cli_reference_lists_every_command_and_option(site):
    import argparse

    from armnav.cli.commands import build_parser
    html = _text(site / "command-line" / "index.html")
    ap = build_parser()
    subs = [a for a in ap._actions if isinstance(a, argparse._SubParsersAction)]
    assert subs
    for name, parser in subs[0].choices.items():
        assert f"armnav {name}" in html, name
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction) or action.help == argparse.SUPPRESS:
                continue                           # -h/--help: every command has it; hidden options
            for opt in action.option_strings:
                assert f"<code>{opt}</code>" in html, f"armnav {name} {opt}"


@slow_site
def test_api_reference_documents_all_of_armnav_all(site):
    import armnav
    html = _text(site / "api" / "index.html")
    hook = _hook()
    for name in armnav.__all__:
        assert f'id="{hook.api_path(getattr(armnav, name))}"' in html, name


def test_getting_started_lists_every_summary_key(paper_reach):
    text = (ROOT / "docs" / "getting-started.md").read_text()
    for key in paper_reach.summary():
        assert f"`{key}`" in text, f"summary.json key {key!r} is not explained in docs/getting-started.md"


def test_getting_started_error_example_is_the_real_message(paper):
    from dataclasses import replace

    import armnav
    text = (ROOT / "docs" / "getting-started.md").read_text()
    shown = re.search(r"armnav: error: (.*)", text).group(1)
    data = paper.to_dict()
    data["landmarks"][1]["radius"] = -0.5
    with pytest.raises(armnav.ScenarioError) as exc:
        armnav.from_dict(data)
    assert str(exc.value) == shown


def test_no_network_at_build_time():
    """No web fonts, no CDN: the site and its build work offline."""
    import yaml
    text = (ROOT / "mkdocs.yml").read_text()
    config = yaml.load(text, Loader=yaml.BaseLoader)     # BaseLoader: ignore !!python tags, if any
    assert config["theme"]["font"] == "false"
    assert "extra_javascript" not in config and "extra_css" not in config
    assert "http" not in re.sub(r"#.*", "", text)


@slow_site
def test_the_site_loads_nothing_from_the_network(site):
    """No external fonts, scripts or stylesheets: the built pages work offline."""
    for page in site.rglob("*.html"):
        html = _text(page)
        assert not re.search(r'<(script|img|link)[^>]+(src|href)="(https?:)?//', html), page


def test_included_markdown_lists_nest_as_on_github():
    fix = _hook().python_markdown_lists
    text = "Intro line:\n- a\n  - b\n    more b\n- c\n```\n  - code\n```\n"
    assert fix(text) == "Intro line:\n\n- a\n    - b\n    more b\n- c\n```\n  - code\n```\n"


@slow_site
def test_how_it_works_is_math_md(site):
    """The page is docs/MATH.md itself (included at build time), every section of it."""
    html = _text(site / "how-it-works" / "index.html")
    for heading in re.findall(r"^## (.+)$", (ROOT / "docs" / "MATH.md").read_text(), flags=re.M):
        words = re.sub(r"[`*]", "", heading).split()[:3]
        assert " ".join(words) in re.sub(r"<[^>]+>", "", html), heading
