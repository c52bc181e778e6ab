"""Parsing a scenario's TOML tables into its frozen dataclasses (:mod:`.schema`): unknown and
missing keys, the angle unit, the landmark names; each dataclass then checks its own fields."""

from __future__ import annotations

import math
from typing import Any

from ..support.errors import ScenarioError
from ..support.text import key as _key, short
from .schema import (EXTRA_TABLES, Arm, Control, Landmark, Obstacle, Scenario, Simulation, _number, _string,
                     landmark_names)


_REQUIRED = {
    "arm": {"base", "lengths", "initial_angles", "link1_limit", "joint_max"},
    "landmarks": {"center", "radius", "eta"},
    "target": {"center", "radius", "eta"},
    "obstacles": {"radius"},
    "control": {"xi", "gain", "tau"},
    "simulation": {"t_final"},
}
_OPTIONAL = {
    "arm": {"angle_unit", "joint_types", "length_limits"},
    "landmarks": {"auto"},
    "target": set(),
    "obstacles": {"center", "beta", "safety", "velocity", "path"},
    "control": {"switching", "max_joint_speed", "attractor", "max_length_speed", "timing"},
    "simulation": {"method", "dt", "rtol", "atol", "stall_speed", "stop_on_stall"},
}
_TOP_REQUIRED = {"arm", "target", "control", "simulation"}
_TOP_OPTIONAL = {"landmarks", "obstacles", *EXTRA_TABLES}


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
    obstacles = tuple(Obstacle(name=f"obstacles[{k}]", **_check_keys(f"obstacles[{k}]", ob, "obstacles"))
                      for k, ob in enumerate(obs))
    ctl = _check_keys("control", data["control"], "control")
    for key in ("switching", "attractor", "timing"):
        if key in ctl:
            _string(f"control.{key}", ctl[key])
    sim = _check_keys("simulation", data["simulation"], "simulation")
    if "method" in sim:
        _string("simulation.method", sim["method"])
    sc = Scenario(arm=Arm(**arm), landmarks=landmarks, target=target, control=Control(**ctl),
                  simulation=Simulation(**sim), obstacles=obstacles,
                  tables={k: data[k] for k in EXTRA_TABLES if k in data})
    return sc


def _degrees_to_radians(arm: dict) -> dict:
    out = dict(arm)
    for key in ("initial_angles", "link1_limit", "joint_max"):
        v = out[key]
        if isinstance(v, list):
            out[key] = [math.radians(_number(f"arm.{key}[{i}]", x)) for i, x in enumerate(v)]
        else:
            out[key] = math.radians(_number(f"arm.{key}", v))
    return out
