"""The player's one HTML page: the viewer's (editing, talking to the server) and report.html's
(the same player with the run inlined, no editing, no network).

The page is ``static/player.html`` with its style, script and boot data inlined, so a report
is one self-contained file.
"""

from __future__ import annotations

import json
import re
from html import escape
from functools import lru_cache
from importlib.resources import files
from pathlib import Path

from ..support.files import write_text


@lru_cache(maxsize=None)
def _asset(name: str) -> str:
    return files(__package__).joinpath("static", name).read_text(encoding="utf-8")


def _script_json(data) -> str:
    """JSON that is safe inside <script>: no "</script>" or "<!--" can appear."""
    from .payload import to_json
    text = data if isinstance(data, str) else to_json(data)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def render(mode: str, *, title: str = "armnav", run: dict | str | None = None) -> str:
    """The page in ``mode`` "viewer" (it fetches the scenario and runs from the server) or
    "report" (``run``, a payload from :func:`~armnav.viewer.payload.run_payload` or its JSON,
    is inlined)."""
    if mode not in ("viewer", "report"):
        raise ValueError(f"`mode` must be \"viewer\" or \"report\", got {mode!r}")
    if mode == "report" and run is None:
        raise ValueError("a report needs its `run`")
    run_json = "null" if run is None else run if isinstance(run, str) else _json(run)
    boot = '{"mode":' + json.dumps(mode) + ',"run":' + run_json + "}"
    values = {"TITLE": escape(title), "MODE": mode, "STYLE": _asset("player.css"),
              "BOOT": _script_json(boot), "SCRIPT": _asset("player.js")}
    # one pass, so nothing inserted (a message in the data, say) is read as a placeholder
    return re.sub(r"__(TITLE|MODE|STYLE|BOOT|SCRIPT)__", lambda m: values[m.group(1)], _asset("player.html"))


def _json(obj) -> str:
    from .payload import to_json
    return to_json(obj)


def report_html(result, *, title: str | None = None) -> str:
    """A self-contained HTML report of a run: the player, the run's data inlined."""
    from .payload import run_payload
    sc = result.scenario
    if result.in_arms_tables:
        links = "/".join(str(a.arm.n) for a in sc.arms)
        title = title or f"armnav: {result.n_arms} arms ({links} links): {result.status}"
    else:
        title = title or f"armnav: {sc.arm.n}-link arm, {len(sc.landmarks)} landmarks: {result.status}"
    run = run_payload(result)
    for part in [run] + run.get("arms", []):   # the player draws joint positions; angles are for API users
        part.pop("angles", None)                # (a quarter of the size)
    return render("report", title=title, run=run)


def write_report(result, path) -> Path:
    """Write :func:`report_html` to ``path`` atomically."""
    path = Path(path)
    write_text(path, report_html(result))
    return path
