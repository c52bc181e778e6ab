"""The editable fields of a scenario, read from the scenario module itself.

The page builds its form from this description, so a key added to a scenario table (a
dataclass field the loader accepts, e.g. a new ``[control]`` option) appears in the viewer
without touching the page: its kind comes from the field's annotation, its default from the
dataclass, and, for a string, its choices from the scenario module's tuple of allowed values
(``_CHOICES`` names them; a string without one is a free text field that the server validates).
"""

from __future__ import annotations

from dataclasses import MISSING, fields

from ..scenario import parser as P, schema as S

# table -> (its dataclass, the loader's name for its keys)
TABLES = {"arm": (S.Arm, "arm"), "control": (S.Control, "control"), "simulation": (S.Simulation, "simulation"),
          "workspace": (S.Workspace, "workspace")}
ITEMS = {"landmarks": (S.Landmark, "landmarks"), "target": (S.Landmark, "target"),
         "obstacles": (S.Obstacle, "obstacles")}
# the other kinds of an [[obstacles]] table (MATH.md section 12): the key that makes the table one,
# the dataclass field that holds it, and the keys every kind has
SHAPES = {"polygons": (S.Polygon, "polygon", "vertices"), "walls": (S.Wall, "segment", "segment")}
# a string field's allowed values: the name of the tuple in armnav.scenario.schema that holds them
_CHOICES = {"switching": "SWITCHING_RULES", "method": "METHODS", "attractor": "ATTRACTORS"}


def _kind(annotation) -> str:
    """number | list | number-or-list | bool | text, from a field's annotation (a string under
    ``from __future__ import annotations``)."""
    a = annotation.__name__ if isinstance(annotation, type) else str(annotation)
    a = a.replace(" ", "").replace("typing.", "")
    if a.startswith("bool"):
        return "bool"
    if a.startswith("str"):
        return "text"
    if a.startswith("tuple"):
        return "list"
    if "tuple" in a:
        return "number-or-list"
    return "number"


def _default(f):
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:  # type: ignore[misc]
        return f.default_factory()         # type: ignore[misc]
    return None


def _keys(cls, kind: str) -> list[dict]:
    required, optional = P._REQUIRED[kind], P._OPTIONAL[kind]
    out = []
    for f in fields(cls):
        if f.name not in required | optional:   # internal fields (a disk's name) are not keys
            continue
        spec = {"key": f.name, "kind": _kind(f.type), "required": f.name in required}
        if not spec["required"]:
            spec["default"] = _default(f)
        choices = getattr(S, _CHOICES.get(f.name, ""), None) if f.name in _CHOICES else None
        if spec["kind"] == "text" and choices:
            spec["kind"], spec["choices"] = "choice", list(choices)
        out.append(spec)
    return out


def _shape_keys(cls, key: str, field_name: str) -> list[dict]:
    """The keys of a polygon's (a wall's) [[obstacles]] table: ``polygon`` (``segment``), required,
    then what it shares with a disk (``beta``, ``safety``), from the dataclass."""
    out = [{"key": key, "kind": "list", "required": True}]
    for f in fields(cls):
        if f.name != field_name and f.name in P._OPTIONAL["obstacles"]:
            out.append({"key": f.name, "kind": _kind(f.type), "required": False, "default": _default(f)})
    return out


def arms_schema() -> dict:
    """The fields of a scenario of several arms beyond the one-arm ones: ``arm`` (one
    ``[[arms]]`` table's keys: ``[arm]``'s, ``link_radius`` and ``gain``) and ``control`` (the
    shared ``[control]`` keys that differ: ``arm_beta`` and ``arm_range`` added, ``gain`` optional)."""
    from ..scenario.arms import ARM_KEYS, DEFAULT_ARM_BETA
    arm = [f for f in _keys(S.Arm, "arm") if f["key"] in ARM_KEYS - {"angle_unit"}]   # link_radius among them
    arm.append({"key": "gain", "kind": "number-or-list", "required": False, "default": None})
    control = [dict(f, required=False, default=None) if f["key"] == "gain" else f for f in _keys(S.Control, "control")]
    control.append({"key": "arm_beta", "kind": "number", "required": False, "default": DEFAULT_ARM_BETA})
    control.append({"key": "arm_range", "kind": "number", "required": False, "default": None})   # none: 1/W
    return {"arm": arm, "control": control}


def schema() -> dict:
    """``{"tables": {name: [field, ...]}, "items": {name: [field, ...]}, "arms": {...}}``; a
    field is ``{"key", "kind", "required", "default"?, "choices"?}``. Tables are ``[arm]``,
    ``[control]``, ``[simulation]``, ``[workspace]``; items are one landmark, the target, one
    obstacle (a disk) and, as ``polygons`` and ``walls``, an [[obstacles]] table that is a polygon
    or a wall; ``arms`` is :func:`arms_schema` (a scenario of several arms)."""
    items = {name: _keys(cls, kind) for name, (cls, kind) in ITEMS.items()}
    for spec in items["obstacles"]:   # a disk's radius: the loader requires it of a disk (only)
        if spec["key"] == "radius":
            spec["required"] = True
            spec.pop("default", None)
    items.update({name: _shape_keys(*shape) for name, shape in SHAPES.items()})
    return {"tables": {name: _keys(cls, kind) for name, (cls, kind) in TABLES.items()},
            "items": items, "arms": arms_schema()}
