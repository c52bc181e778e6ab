"""How to install one of armnav's optional extras (``tune``, ``view``, ``physics``,
``distributed``), as the message that needs it says it: from PyPI, ``pip install
"armnav[tune]"``; from a clone or a local folder (as the README installs it), pip needs the
folder, ``pip install ".[tune]"`` (``-e`` for an editable install, as the test set-up has)."""

from __future__ import annotations

import json
from pathlib import Path
from urllib.parse import unquote, urlparse


def _local_source() -> tuple[Path, bool] | None:
    """(folder, editable) when armnav was installed from a local folder or runs from a clone's
    ``src`` (PYTHONPATH), else None (an install from an index)."""
    from importlib import metadata
    here = Path(__file__).resolve().parents[1]   # src/armnav
    try:
        dist = metadata.distribution("armnav")
        raw = dist.read_text("direct_url.json")
    except metadata.PackageNotFoundError:
        dist, raw = None, None
    if raw:
        try:
            info = json.loads(raw)
            url = urlparse(info.get("url", ""))
            if url.scheme == "file":
                return Path(unquote(url.path)), bool(info.get("dir_info", {}).get("editable"))
        except (ValueError, AttributeError):
            pass
    root = here.parent.parent   # src/armnav -> the clone
    if (root / "pyproject.toml").is_file() and here.parent.name == "src":
        return root, True
    return None


def install_hint(extra: str) -> str:
    """The pip command that installs ``extra`` for this installation of armnav."""
    local = _local_source()
    if local is None:
        return f'pip install "armnav[{extra}]"'
    folder, editable = local
    try:
        shown = "." if Path.cwd().resolve() == folder.resolve() else str(folder)
    except OSError:   # the working folder is gone
        shown = str(folder)
    return f'pip install {"-e " if editable else ""}"{shown}[{extra}]"'
