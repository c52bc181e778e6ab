"""Reading a scenario's TOML text: every way a file can fail to be a TOML document is one
ScenarioError (the scenario's own keys are checked by :mod:`armnav.scenario.schema`)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from .errors import ScenarioError
from .text import key as _key, short


MAX_FILE_BYTES = 16 << 20   # a scenario is a few kB; anything this large is not one
MAX_DEPTH = 8               # tables and arrays nest at most 3 deep in a scenario


def read_tables(path: str | Path) -> dict:
    """The parsed TOML of a scenario file, unvalidated (``[sweep]`` and ``[tune]`` included).

    Every way a file can fail to be a TOML document is one ScenarioError: unreadable, too
    large, not UTF-8 (UTF-16/32 named by their byte-order mark; a UTF-8 one is allowed),
    malformed, integers with more digits than Python converts, nesting too deep.
    """
    path = Path(path)
    shown = short(str(path))
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario file {shown}: {exc.strerror}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(f"scenario file {shown} is larger than {MAX_FILE_BYTES >> 20} MiB: not a scenario")
    return loads_tables(_decode(raw, shown), f" in {shown}")


def loads_tables(text: str, where: str = "") -> dict:
    """The parsed TOML ``text`` (unvalidated), every failure one ScenarioError: malformed,
    integers with more digits than Python converts, nesting too deep. ``where``: e.g. " in x.toml"."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"malformed TOML{where}: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"malformed TOML{where}: arrays or tables nested too deeply") from None
    except ValueError as exc:   # e.g. an integer past Python's 4300-digit conversion limit
        raise ScenarioError(f"malformed TOML{where}: {short(str(exc), 120)}") from None
    check_depth(data)
    return data


_BOMS = ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"),
         (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16"))


def _decode(raw: bytes, shown: str) -> str:
    for bom, name in _BOMS:
        if raw.startswith(bom):
            raise ScenarioError(f"scenario file {shown} is {name} text: save it as UTF-8")
    if raw.startswith(b"\xef\xbb\xbf"):   # a UTF-8 byte-order mark, as some editors write
        raw = raw[3:]
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise ScenarioError(f"scenario file {shown} is not UTF-8 text: byte 0x{raw[exc.start]:02x} at "
                            f"offset {exc.start} (line {line}); save it as UTF-8") from None


def check_depth(data) -> None:
    """No value nested deeper than MAX_DEPTH (iteratively: a deep value must not overflow the stack)."""
    stack = [(data, "", 0)]
    while stack:
        value, where, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ScenarioError(f"`{where}` nests tables or arrays {MAX_DEPTH}+ levels deep; a scenario "
                                f"needs at most 3")
        if isinstance(value, dict):
            stack += [(v, f"{where}.{_key(k)}" if where else _key(k), depth + 1) for k, v in value.items()]
        elif isinstance(value, list):
            stack += [(v, f"{where}[{i}]", depth + 1) for i, v in enumerate(value)]
