"""Writing a scenario's tables as TOML (``Scenario.to_toml``, the files armnav writes):
the inverse of ``tomllib.loads`` for the tables a scenario has."""

from __future__ import annotations

import math

import numpy as np


def toml_text(tables: dict) -> str:
    """TOML for nested tables as ``tomllib`` returns them (tables, arrays of tables, strings,
    bools, integers, floats, lists): ``tomllib.loads(toml_text(d)) == d``."""
    out: list[str] = []

    def emit(name: str, table: dict, header: str) -> None:
        out.append(header)
        subs = []
        for k, v in table.items():
            if isinstance(v, dict) or (isinstance(v, list) and v and all(isinstance(x, dict) for x in v)):
                subs.append((k, v))
            else:
                out.append(f"{_toml_key(k)} = {_toml_value(v)}")
        out.append("")
        for k, v in subs:
            sub = f"{name}.{_toml_key(k)}"
            for t in ([v] if isinstance(v, dict) else v):
                emit(sub, t, f"[{sub}]" if isinstance(v, dict) else f"[[{sub}]]")

    scalars = {k: v for k, v in tables.items() if not isinstance(v, (dict, list))}
    for k, v in scalars.items():
        out.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for k, v in tables.items():
        if k in scalars:
            continue
        if isinstance(v, dict):
            emit(_toml_key(k), v, f"[{_toml_key(k)}]")
        elif v and all(isinstance(t, dict) for t in v):
            for t in v:
                emit(_toml_key(k), t, f"[[{_toml_key(k)}]]")
        else:   # a top-level array that is no array of tables (or an empty one): before any header
            out.insert(0, f"{_toml_key(k)} = {_toml_value(v)}")
    return "\n".join(out)


def _toml_key(k) -> str:
    import re
    k = str(k)
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _toml_string(k)


def _toml_string(s: str) -> str:
    escapes = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}
    return '"' + "".join(escapes.get(ch) or (f"\\u{ord(ch):04x}" if ord(ch) < 0x20 or ord(ch) == 0x7f else ch)
                         for ch in s) + '"'


def _toml_value(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):   # an inline table (inside an array of values)
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    f = float(v)
    return repr(f) if math.isfinite(f) else ("nan" if f != f else ("inf" if f > 0 else "-inf"))
