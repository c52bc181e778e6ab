"""Parsing a scenario's TOML tables into its frozen dataclasses (:mod:`.schema`): unknown and
missing keys, the angle unit, the landmark names; each dataclass then checks its own fields."""

from __future__ import annotations

import math
from typing import Any

from ..support.errors import ScenarioError
from ..support.text import angles_quoted_in, key as _key, short
from .schema import (EXTRA_TABLES, Arm, Control, Landmark, Obstacle, Polygon, Scenario, Simulation, Wall,
                     Workspace, _number, _string, landmark_names)


_REQUIRED = {
    "arm": {"base", "lengths", "initial_angles"},
    "landmarks": {"center", "radius", "eta"},
    "target": {"center", "radius", "eta"},
    "obstacles": set(),
    "workspace": {"bounds"},
    "control": {"xi", "gain", "tau"},
    "simulation": {"t_final"},
}
_OPTIONAL = {
    "arm": {"angle_unit", "joint_types", "length_limits", "link1_limit", "joint_max", "angle_limits",
            "self_collision", "link_radius"},
    "landmarks": {"auto"},
    "target": set(),
    "obstacles": {"center", "radius", "beta", "safety", "velocity", "path", "polygon", "segment"},
    "workspace": {"beta"},
    "control": {"switching", "max_joint_speed", "attractor", "max_length_speed", "timing"},
    "simulation": {"method", "dt", "rtol", "atol", "stall_speed", "stop_on_stall"},
}
_TOP_REQUIRED = {"arm", "target", "control", "simulation"}
_TOP_OPTIONAL = {"landmarks", "obstacles", "workspace", *EXTRA_TABLES}
# the kinds of an [[obstacles]] table, by the key that makes it one (MATH.md sections 8, 12)
_DISK_KEYS, _POLYGON_KEYS, _WALL_KEYS = {"center", "radius", "velocity", "path"}, {"polygon"}, {"segment"}


def _check_keys(where: str, table: Any, kind: str) -> dict:
    if not isinstance(table, dict):
        raise ScenarioError(f"`{where}` must be a table, got {short(table)}")
    unknown = sorted(set(table) - _REQUIRED[kind] - _OPTIONAL[kind])
    if unknown:
        raise ScenarioError(f"unknown key `{where}.{_key(unknown[0])}` (known: "
                            f"{', '.join(sorted(_REQUIRED[kind] | _OPTIONAL[kind]))})")
    missing = sorted(_REQUIRED[kind] - set(table))
    if missing:
        raise ScenarioError(f"missing key `{where}.{missing[0]}`")
    return table


def parse(data: dict) -> Scenario:
    """The scenario of parsed TOML tables, its own tables checked; the other tables it may
    carry ([physics], [sweep], [tune]) are kept as read. Use :func:`armnav.scenario.loading.from_dict`,
    which also checks those with their own readers."""
    if not isinstance(data, dict):
        raise ScenarioError(f"a scenario must be a table, got {short(data)}")
    unknown = sorted(set(data) - _TOP_REQUIRED - _TOP_OPTIONAL)
    if unknown:
        raise ScenarioError(f"unknown key `{_key(unknown[0])}` (known: "
                            f"{', '.join(sorted(_TOP_REQUIRED | _TOP_OPTIONAL))})")
    missing = sorted(_TOP_REQUIRED - set(data))
    if missing:
        raise ScenarioError(f"missing table `[{missing[0]}]`")
    arm = dict(_check_keys("arm", data["arm"], "arm"))
    unit = _string("arm.angle_unit", arm.pop("angle_unit", "rad"))
    if unit not in ("rad", "deg"):
        raise ScenarioError(f"`arm.angle_unit` must be \"rad\" or \"deg\", got {short(unit)}")
    if unit == "deg":
        arm = _degrees_to_radians(arm)
    lms = data.get("landmarks", [])
    if not isinstance(lms, list):
        raise ScenarioError(f"`landmarks` must be an array of tables ([[landmarks]]), got {short(lms)}")
    names = landmark_names(isinstance(lm, dict) and lm.get("auto") is True for lm in lms)   # LM1.., a1..
    landmarks = tuple(Landmark(name=name, **_check_keys(name, lm, "landmarks")) for name, lm in zip(names, lms))
    target = Landmark(name="target", **_check_keys("target", data["target"], "target"))
    obs = data.get("obstacles", [])
    if not isinstance(obs, list):
        raise ScenarioError(f"`obstacles` must be an array of tables ([[obstacles]]), got {short(obs)}")
    obstacles, polygons, walls = [], [], []
    for k, ob in enumerate(obs):
        kind, table = _obstacle(f"obstacles[{k}]", ob)
        {"disk": obstacles, "polygon": polygons, "segment": walls}[kind].append(table)
    workspace = None
    if "workspace" in data:
        workspace = Workspace(**_check_keys("workspace", data["workspace"], "workspace"))
    ctl = _check_keys("control", data["control"], "control")
    for key in ("switching", "attractor", "timing"):
        if key in ctl:
            _string(f"control.{key}", ctl[key])
    sim = _check_keys("simulation", data["simulation"], "simulation")
    if "method" in sim:
        _string("simulation.method", sim["method"])
    with angles_quoted_in(unit):   # messages quote the angles as the file wrote them
        return Scenario(arm=Arm(**arm), landmarks=landmarks, target=target, control=Control(**ctl),
                        simulation=Simulation(**sim), obstacles=tuple(obstacles),
                        tables={k: data[k] for k in EXTRA_TABLES if k in data},
                        polygons=tuple(polygons), walls=tuple(walls), workspace=workspace)


def _obstacle(where: str, table) -> tuple[str, object]:
    """An ``[[obstacles]]`` table as its kind ("disk", "polygon" or "segment") and its object:
    exactly one of a disk's `center`/`path`, `polygon`, `segment`."""
    table = _check_keys(where, table, "obstacles")
    kinds = [name for name, keys in (("disk", _DISK_KEYS), ("polygon", _POLYGON_KEYS), ("segment", _WALL_KEYS))
             if keys & set(table)]
    if len(kinds) != 1:
        given = ", ".join(f"`{k}`" for k in sorted(set(table) & (_DISK_KEYS | _POLYGON_KEYS | _WALL_KEYS)))
        raise ScenarioError(f"`{where}` must be one kind of obstacle: a disk (`center` or `path`, with "
                            f"`radius`), a `polygon` or a `segment`, got {given or 'none of them'}")
    kind = kinds[0]
    if kind == "disk":
        if "radius" not in table:
            raise ScenarioError(f"missing key `{where}.radius`")
        return kind, Obstacle(name=where, **table)
    extra = {k: table[k] for k in ("beta", "safety") if k in table}
    if kind == "polygon":
        return kind, Polygon(vertices=table["polygon"], name=where, **extra)
    return kind, Wall(segment=table["segment"], name=where, **extra)


def _degrees_to_radians(arm: dict) -> dict:
    out = dict(arm)
    for key in ("initial_angles", "link1_limit", "joint_max", "angle_limits"):
        if key not in out:
            continue
        v = out[key]
        if key == "angle_limits" and isinstance(v, list):   # [[min, max], ...]
            out[key] = [[math.radians(_number(f"arm.{key}[{i}][{j}]", x)) for j, x in enumerate(pair)]
                        if isinstance(pair, list) else pair for i, pair in enumerate(v)]
        elif isinstance(v, list):
            out[key] = [math.radians(_number(f"arm.{key}[{i}]", x)) for i, x in enumerate(v)]
        else:
            out[key] = math.radians(_number(f"arm.{key}", v))
    return out
