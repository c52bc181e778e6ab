"""MkDocs hook: the pages that are generated from the code, so that they cannot drift from it.

- ``<!-- armnav:scenario-reference -->``: every key the scenario loader accepts (the key sets of
  ``armnav.scenario.schema``), with its type and meaning from the numpydoc ``Parameters`` of the class
  that holds it, its default from the dataclass field, and the ``Unit:`` / ``Constraint:``
  sentences of that description in their own columns.
- ``<!-- armnav:cli-reference -->``: every command and option of ``armnav.cli.commands.build_parser()``.
- ``<!-- armnav:api-reference -->``: one mkdocstrings block per name in ``armnav.__all__``.
- The gallery: every ``examples/*.py`` is run during the build (``python examples/X.py OUT``
  semantics, in this process); its page is its docstring, its source, what it printed and the
  figures it wrote. ``<!-- armnav:output SCRIPT FILE -->`` includes a text file it wrote.

Anything the generators cannot document is logged as a warning, which fails ``--strict``.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import dataclasses
import importlib
import inspect
import io
import logging
import os
import re
import runpy
import sys
import tempfile
import time
import warnings
from pathlib import Path

log = logging.getLogger("mkdocs.hooks.armnav")
ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
GALLERY = "gallery"
SHOWN = {".png", ".json", ".txt", ".toml", ".csv"}   # what the gallery keeps of an example's outputs

# -- scenario reference ---------------------------------------------------------------------

# the class whose fields a table's keys are (scenario tables: looked up in armnav.scenario.schema by
# matching fields when not listed here)
TABLE_CLASSES = {
    "arm": "armnav.scenario.schema:Arm",
    "landmarks": "armnav.scenario.schema:Landmark",
    "target": "armnav.scenario.schema:Landmark",
    "obstacles": "armnav.scenario.schema:Obstacle",
    "workspace": "armnav.scenario.schema:Workspace",
    "control": "armnav.scenario.schema:Control",
    "simulation": "armnav.scenario.schema:Simulation",
    "sweep": "armnav.scenario.sampling:SweepSpec",
    "tune": "armnav.studies.tune:TuneSpec",
    "physics": "armnav.scenario.physics_table:PhysicsSpec",
}
ARRAYS_OF_TABLES = {"landmarks", "obstacles"}
UNIT = re.compile(r"\s*Unit:\s*(.*?)\.(?=\s|$)")
CONSTRAINT = re.compile(r"\s*Constraint:\s*(.*?)\.(?=\s|$)")


def _import(spec: str):
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def _parse_numpy(doc, parser):
    try:
        return doc.parse(parser.numpy, warnings=False)   # no parent object here: no type warnings
    except TypeError:                                    # a griffe without that option
        return doc.parse(parser.numpy)


def _docstring_params(cls) -> dict:
    """name -> (type, description, default) from the class's numpydoc Parameters and Other Parameters."""
    from griffe import Docstring, Parser
    out = {}
    sections = _parse_numpy(Docstring(cls.__doc__ or ""), Parser)
    for s in sections:
        if s.kind.value in ("parameters", "other parameters"):
            for p in s.value:
                out[p.name] = (p.annotation or "", " ".join(p.description.split()), p.default)
    return out


def _default(cls, key):
    fields = {f.name: f for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) else {}
    f = fields.get(key)
    if f is None or (f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING):
        return None
    value = f.default if f.default is not dataclasses.MISSING else f.default_factory()
    return "none" if value is None else _toml(value)


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{}" if not value else "{" + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + "}"
    return repr(value)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def scenario_tables() -> list[dict]:
    """Every table the loader accepts, with its keys: the data of the scenario reference."""
    from armnav.scenario import parser as scenario
    required_tables = set(scenario._TOP_REQUIRED)
    tables = []
    names = [n for n in TABLE_CLASSES if n in scenario._TOP_REQUIRED | scenario._TOP_OPTIONAL]
    names += sorted((scenario._TOP_REQUIRED | scenario._TOP_OPTIONAL) - set(names))
    for name in names:
        cls = _import(TABLE_CLASSES[name]) if name in TABLE_CLASSES else _find_class(name)
        if name in scenario._REQUIRED:
            required, keys = scenario._REQUIRED[name], scenario._REQUIRED[name] | scenario._OPTIONAL.get(name, set())
        elif cls is not None and hasattr(cls, "KEYS"):
            required, keys = set(), set(cls.KEYS)
        else:
            required, keys = set(), set()
        docs = _docstring_params(cls) if cls is not None else {}
        order = [f.name for f in dataclasses.fields(cls)] if cls is not None and dataclasses.is_dataclass(cls) else []
        ordered = [k for k in order if k in keys] + sorted(keys - set(order))
        rows = []
        for key in ordered:
            type_, text, doc_default = docs.get(key, ("", "", None))
            unit = UNIT.search(text)
            constraint = CONSTRAINT.search(text)
            meaning = CONSTRAINT.sub("", UNIT.sub("", text)).strip()
            rows.append({"key": key, "type": type_, "required": key in required,
                         "default": None if key in required else (_default(cls, key) or doc_default),
                         "unit": unit.group(1) if unit else "", "constraint": constraint.group(1) if constraint else "",
                         "meaning": meaning})
        tables.append({"name": name, "array": name in ARRAYS_OF_TABLES, "required": name in required_tables,
                       "class": None if cls is None else f"{cls.__module__}.{cls.__qualname__}",
                       "doc": _summary(cls), "keys": rows})
    return tables


def _find_class(name):
    """A dataclass of armnav.scenario.schema whose fields hold every key of table ``name``."""
    from armnav.scenario import parser as scenario
    keys = scenario._REQUIRED.get(name, set()) | scenario._OPTIONAL.get(name, set())
    for obj in vars(scenario).values():
        if isinstance(obj, type) and dataclasses.is_dataclass(obj) and keys \
                and keys <= {f.name for f in dataclasses.fields(obj)}:
            return obj
    return None


def _summary(cls) -> str:
    doc = (cls.__doc__ or "").strip() if cls is not None else ""
    return " ".join(doc.split("\n\n")[0].split())


def scenario_reference() -> str:
    out = []
    for t in scenario_tables():
        head = f"[[{t['name']}]]" if t["array"] else f"[{t['name']}]"
        out.append(f"### `{head}`\n")
        need = "required" if t["required"] else "optional"
        if t["array"]:
            need = "zero or more, visited in the order written" if t["name"] == "landmarks" else "zero or more"
        public = {api_path(o) for _, o in public_api()}
        where = ""
        if t["class"] in public:
            where = f" Read into [`{t['class'].rsplit('.', 1)[1]}`][{t['class']}]."
        elif t["class"]:
            where = f" Read into `{t['class']}`."
        out.append(f"*{need}.* {t['doc']}{where}\n")
        if t["class"] is None:
            log.warning(f"scenario reference: no class documents table [{t['name']}]: add it to TABLE_CLASSES "
                        f"in docs/hooks/armnav_docs.py")
        out.append("| key | type | default | unit | constraint | meaning |")
        out.append("|---|---|---|---|---|---|")
        for k in t["keys"]:
            if not k["meaning"]:
                log.warning(f"scenario reference: `{t['name']}.{k['key']}` has no description: list it under "
                            f"Parameters in the docstring of {t['class']}")
            default = "**required**" if k["required"] else (f"`{k['default']}`" if k["default"] else "")
            out.append(f"| `{k['key']}` | {_cell(k['type'])} | {default} | {_cell(k['unit'])} | "
                       f"{_cell(k['constraint'])} | {_cell(k['meaning'])} |")
        out.append("")
    return "\n".join(out)


# -- command-line reference -----------------------------------------------------------------

def _subcommands(parser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield name, helps.get(name, ""), sub


def _option_rows(parser):
    rows = []
    for a in parser._actions:
        if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)) or a.help == argparse.SUPPRESS:
            continue                              # -h (every command has it); hidden options
        if a.option_strings:
            name = ", ".join(f"`{s}`" for s in a.option_strings)
            if a.nargs != 0:
                meta = a.metavar or ("{" + ",".join(map(str, a.choices)) + "}" if a.choices else a.dest.upper())
                name += f" `{meta}`" + (" ..." if a.nargs in ("+", "*") else "")
        else:
            name = f"`{a.metavar or a.dest}`" + (" (optional)" if a.nargs == "?" else "")
        default = a.default
        shown = "" if default in (None, False, argparse.SUPPRESS) or a.nargs == 0 else f"`{default}`"
        choices = ", ".join(f"`{c}`" for c in a.choices) if a.choices else ""
        if not a.help:
            log.warning(f"command-line reference: `{parser.prog}` argument {a.dest!r} has no help text")
        rows.append(f"| {name} | {_cell(a.help or '')} | {choices} | {shown} |")
    return rows


def _usage(parser) -> str:
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "96"      # argparse wraps to the terminal; fix it for a stable page
    try:
        return parser.format_usage().strip()
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old


def cli_reference() -> str:
    from armnav.cli.commands import build_parser
    ap = build_parser()
    out = ["```text", _usage(ap), "```", "", ap.description or "", "",
           "| option | meaning | choices | default |", "|---|---|---|---|", *_option_rows(ap), ""]
    for name, short, sub in _subcommands(ap):
        out += [f"## `armnav {name}`", "", f"*{short}*" if short else "", ""]
        out += ["```text", _usage(sub), "```", ""]
        if sub.description:
            out += [sub.description, ""]
        out += ["| argument | meaning | choices | default |", "|---|---|---|---|", *_option_rows(sub), ""]
    return "\n".join(out)


def cli_commands() -> list[str]:
    from armnav.cli.commands import build_parser
    return [name for name, _, _ in _subcommands(build_parser())]


# -- API reference --------------------------------------------------------------------------

def public_api() -> list[tuple[str, object]]:
    import armnav
    return [(name, getattr(armnav, name)) for name in armnav.__all__]


def api_path(obj) -> str:
    """Where mkdocstrings finds a public object: its defining module and name (a module: its name)."""
    return obj.__name__ if inspect.ismodule(obj) else f"{obj.__module__}.{obj.__qualname__}"


def api_reference() -> str:
    groups = {"Functions": [], "Scenario classes": [], "Results and models": [], "Errors and warnings": [],
              "Modules": []}
    from armnav.scenario import parser as scenario
    for name, obj in public_api():
        path = api_path(obj)
        if inspect.ismodule(obj):
            groups["Modules"].append(path)
        elif isinstance(obj, type) and issubclass(obj, BaseException):
            groups["Errors and warnings"].append(path)
        elif isinstance(obj, type) and obj.__module__ == scenario.__name__:
            groups["Scenario classes"].append(path)
        elif isinstance(obj, type):
            groups["Results and models"].append(path)
        else:
            groups["Functions"].append(path)
    out = []
    for title, paths in groups.items():
        if paths:
            out.append(f"## {title}\n")
            out += [f"::: {p}\n" for p in paths]
    return "\n".join(out)


# -- gallery --------------------------------------------------------------------------------

@dataclasses.dataclass
class Example:
    stem: str
    title: str
    body: str
    source: str
    output: str = ""
    files: dict = dataclasses.field(default_factory=dict)   # relative path -> bytes
    seconds: float = 0.0
    thumbnail: str | None = None     # the script's THUMBNAIL, else its first figure


def example_scripts() -> list[Path]:
    return sorted(EXAMPLES.glob("*.py"))


def _split_docstring(source: str) -> tuple[str, str, str]:
    tree = ast.parse(source)
    doc = ast.get_docstring(tree) or ""
    if not doc:
        return "", "", source
    first = tree.body[0]
    lines = source.splitlines(keepends=True)
    rest = "".join(lines[first.end_lineno:]).lstrip("\n")
    title, _, body = doc.partition("\n")
    return title.strip(), body.strip(), rest


def run_example(script: Path, out_dir: Path) -> Example:
    """Run ``script`` as ``python script OUT_DIR`` would, here; collect what it printed and wrote."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    source = script.read_text(encoding="utf-8")
    title, body, code = _split_docstring(source)
    if not title:
        log.warning(f"gallery: {script.name} has no docstring (its first line is the page title)")
    ex = Example(script.stem, title or script.stem, body, code)
    buf = io.StringIO()
    argv = sys.argv
    start = time.perf_counter()
    try:
        sys.argv = [str(script), str(out_dir)]
        with contextlib.redirect_stdout(buf), warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            ex.thumbnail = runpy.run_path(str(script), run_name="__main__").get("THUMBNAIL")
        for w in caught:   # armnav's own warnings (and the script's) fail the build: an example must not warn
            if "armnav" in w.filename or Path(w.filename) == script:
                log.warning(f"gallery: {script.name} warned: {w.category.__name__}: {w.message}")
    except SystemExit as exc:
        if exc.code not in (None, 0):
            raise RuntimeError(f"gallery: {script.name} exited with {exc.code}:\n{buf.getvalue()}") from None
    finally:
        sys.argv = argv
        plt.close("all")
    ex.seconds = time.perf_counter() - start
    ex.output = buf.getvalue()
    written = sorted((p for p in out_dir.rglob("*") if p.is_file()), key=lambda p: (p.stat().st_mtime_ns, p))
    for path in written:                      # in the order the script wrote them
        if path.suffix in SHOWN and path.stat().st_size < 2**20:
            ex.files[path.relative_to(out_dir).as_posix()] = path.read_bytes()
    return ex


def example_page(ex: Example) -> str:
    figures = [p for p in ex.files if p.endswith(".png")]
    out = [f"# {ex.title}", "", ex.body, "",
           f"The script: [`examples/{ex.stem}.py`]({ex.stem}.py); run it with "
           f"`python examples/{ex.stem}.py OUT_DIR`. The figures and the output below were made by running it "
           f"while these pages were built ({ex.seconds:.1f} s).", "",
           "```python", ex.source.rstrip(), "```", ""]
    if ex.output.strip():
        out += ["What it printed:", "", "```text", ex.output.rstrip(), "```", ""]
    for fig in figures:
        out += [f"![{fig}]({ex.stem}/{fig})", "", f"*`{fig}`*", ""]
    return "\n".join(out)


def gallery_index(examples: list[Example]) -> str:
    rows = []
    for ex in examples:
        figures = [p for p in ex.files if p.endswith(".png")]
        if ex.thumbnail is not None and ex.thumbnail not in figures:
            log.warning(f"gallery: {ex.stem}.py names THUMBNAIL = {ex.thumbnail!r}, which it did not write")
        first = ex.thumbnail if ex.thumbnail in figures else (figures[0] if figures else None)
        thumb = f'[![{first}]({ex.stem}/{first}){{ width="220" }}]({ex.stem}.md)' if first else ""
        rows.append(f"| [{ex.title}]({ex.stem}.md) | `examples/{ex.stem}.py` | {thumb} |")
    return "\n".join(["| example | script | |", "|---|---|---|", *rows])


# -- MkDocs events --------------------------------------------------------------------------

_examples: list[Example] = []


def on_config(config, **kwargs):
    nav = config.get("nav") or []
    for entry in nav:
        if isinstance(entry, dict) and "Gallery" in entry:
            generated = [f"{GALLERY}/{s.stem}.md" for s in example_scripts()]
            entry["Gallery"] = [p for p in entry["Gallery"] if p not in generated] + generated
    return config


def on_files(files, config, **kwargs):
    from mkdocs.structure.files import File
    _examples.clear()
    with tempfile.TemporaryDirectory(prefix="armnav-gallery-") as tmp:
        for script in example_scripts():
            out_dir = Path(tmp) / script.stem
            out_dir.mkdir()
            ex = run_example(script, out_dir)
            log.info(f"gallery: ran {script.name} in {ex.seconds:.1f} s")
            _examples.append(ex)
    for ex in _examples:
        files.append(File.generated(config, f"{GALLERY}/{ex.stem}.md", content=example_page(ex)))
        files.append(File.generated(config, f"{GALLERY}/{ex.stem}.py",
                                    content=(EXAMPLES / f"{ex.stem}.py").read_bytes()))
        for rel, data in ex.files.items():
            files.append(File.generated(config, f"{GALLERY}/{ex.stem}/{rel}", content=data))
    return files


_OUTPUT = re.compile(r"<!-- armnav:output (\S+) (\S+) -->")
_INCLUDE = re.compile(r"<!-- armnav:include (\S+) -->")
_ITEM = re.compile(r"^( *)([-*+]|\d+\.) ")


def python_markdown_lists(text: str) -> str:
    """GitHub-style Markdown lists as Python-Markdown reads them, for the included files.

    Python-Markdown nests a list only under 4 spaces (GitHub: 2) and starts one only after a
    blank line (GitHub: also right after a paragraph line). Code fences are left alone.
    """
    out, fence, prev = [], False, ""
    for line in text.splitlines():
        if line.lstrip().startswith("```"):
            fence = not fence
        m = None if fence else _ITEM.match(line)
        if m:
            indent = len(m.group(1))
            line = " " * (4 * ((indent + 1) // 2)) + line[indent:]
            if prev.strip() and not _ITEM.match(prev) and not prev.startswith(" ") and indent == 0:
                out.append("")
        out.append(line)
        prev = line
    return "\n".join(out) + "\n"


def _include(match) -> str:
    path = ROOT / match.group(1)
    if not path.is_file():
        log.warning(f"armnav:include: no file {match.group(1)!r}")
        return ""
    return python_markdown_lists(path.read_text(encoding="utf-8"))


def _include_output(match) -> str:
    stem, rel = match.groups()
    for ex in _examples:
        if ex.stem == stem and rel in ex.files:
            lang = "json" if rel.endswith(".json") else "toml" if rel.endswith(".toml") else "text"
            return f"```{lang}\n{ex.files[rel].decode().rstrip()}\n```"
    log.warning(f"armnav:output: example {stem!r} wrote no {rel!r}")
    return ""


def on_page_markdown(markdown, page, config, files, **kwargs):
    if "<!-- armnav:" not in markdown:
        return markdown
    markdown = _INCLUDE.sub(_include, markdown)
    for marker, make in (("scenario-reference", scenario_reference), ("cli-reference", cli_reference),
                         ("api-reference", api_reference), ("gallery-index", lambda: gallery_index(_examples))):
        if f"<!-- armnav:{marker} -->" in markdown:
            markdown = markdown.replace(f"<!-- armnav:{marker} -->", make())
    return _OUTPUT.sub(_include_output, markdown)
