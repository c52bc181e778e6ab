"""The scenario of several arms (MATH.md section 11): ``[[arms]]`` tables, a shared
``[control]``, ``[simulation]`` and ``[[obstacles]]``.

Each ``[[arms]]`` table holds what ``[arm]`` holds (``base``, ``lengths``, ``initial_angles``,
``link1_limit``, ``joint_max``, ``angle_limits``, ``joint_types``, ``length_limits``,
``self_collision``, ``link_radius`` (default 0: the links as segments; the arm's field, also the
arm-to-arm pairs'), ``angle_unit``) and also ``gain`` (default ``[control] gain``), its own
``[[arms.landmarks]]`` and ``[arms.target]``. ``[[obstacles]]`` (disks, polygons, walls) and
``[workspace]`` are shared. ``[control]`` adds ``arm_beta``, the weight
of the arm-to-arm terms. Every arm becomes a one-arm :class:`~armnav.scenario.schema.Scenario`,
checked as one (its messages name ``arms[a]``), and the arms are checked against each other:
at t = 0 every link keeps more than r_a + r_b from every point of every other arm.
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass, field, replace

import numpy as np

from ..support import checks
from ..support.errors import ScenarioError
from ..core.clearance import distances
from .schema import EXTRA_TABLES, Scenario
from .parser import parse
from .toml_writer import toml_text
from ..support.text import key as _key, short

DEFAULT_ARM_BETA = 0.01    # as an obstacle's beta (scenario.DEFAULT_OBSTACLE_BETA)
ARM_KEYS = {"base", "lengths", "initial_angles", "link1_limit", "joint_max", "joint_types", "length_limits",
            "angle_unit", "angle_limits", "self_collision", "link_radius"}
ARMS_ONLY = {"gain", "landmarks", "target"}
TOP_KEYS = {"arms", "control", "simulation", "obstacles", "workspace", *EXTRA_TABLES}
SHARED = ("simulation", "obstacles", "polygons", "walls", "workspace")   # every arm's the same


@dataclass(frozen=True, eq=False)
class ArmsScenario:
    """K arms in one workspace: one one-arm scenario each (its arm, landmarks, target and
    gains; the shared control, simulation, obstacles and workspace) and arm_beta. Each arm's
    link radius is its Arm's ``link_radius``; ``link_radii`` reads them (given, it sets them).

    Examples
    --------
    >>> import armnav
    >>> sc = armnav.scenario.arms.two_arm_example()
    >>> sc.n_arms, [a.arm.n for a in sc.arms]
    (2, [3, 3])
    """

    arms: tuple[Scenario, ...]
    link_radii: tuple[float, ...] | None = None
    arm_beta: float = DEFAULT_ARM_BETA
    tables: dict = field(default_factory=dict)
    arm_range: float = math.inf   # the pairs' range rho (MATH.md section 11): inf, none (1/W)

    def __post_init__(self):
        object.__setattr__(self, "arms", tuple(self.arms))
        k = len(self.arms)
        if k < 1:
            raise ScenarioError("`arms` must hold at least one [[arms]] table, got none")
        if self.link_radii is not None:   # given: each arm's link_radius (the Arm holds it)
            radii = tuple(checks.nonnegative(f"arms[{a}].link_radius", r) for a, r in enumerate(self.link_radii))
            if len(radii) != k:
                raise ScenarioError(f"`link_radii` must have one entry per arm ({k}), got {len(radii)}")
            object.__setattr__(self, "arms", tuple(
                sc if sc.arm.link_radius == r else sc.replace(arm=replace(sc.arm, link_radius=r))
                for sc, r in zip(self.arms, radii)))
        object.__setattr__(self, "link_radii", tuple(sc.arm.link_radius for sc in self.arms))
        object.__setattr__(self, "arm_beta", checks.positive("control.arm_beta", self.arm_beta))
        rho = checks.as_float("control.arm_range", self.arm_range) if checks.is_real(self.arm_range) else math.nan
        if not rho > 0:
            raise ScenarioError(f"`control.arm_range` must be > 0 (a length; leave it out for no range), "
                                f"got {short(self.arm_range)}")
        object.__setattr__(self, "arm_range", rho)
        first = self.arms[0]
        for a, sc in enumerate(self.arms[1:], 1):
            if any(getattr(sc, f) != getattr(first, f) for f in SHARED):
                raise ScenarioError(f"`arms[{a}]`: every arm shares [simulation], [[obstacles]] and [workspace]")
        self._check_apart()

    def _check_apart(self):
        """At t = 0 every link keeps more than r_a + r_b from every point of every other arm."""
        pts = [sc.arm.chain.positions(sc.arm.initial_state) for sc in self.arms]
        for a in range(len(self.arms)):
            for b in range(len(self.arms)):
                if a == b:
                    continue
                d = distances(pts[a], pts[b])              # (n_a links, n_b + 1 points)
                need = self.link_radii[a] + self.link_radii[b]
                i, j = np.unravel_index(int(np.argmin(d)), d.shape)
                if not d[i, j] > need:
                    what = "the base" if j == 0 else (f"joint {j + 1}" if j < d.shape[1] - 1 else "the end effector")
                    raise ScenarioError(
                        f"`arms[{b}].initial_angles`: arms[{a}] and arms[{b}] overlap at the start: link {i + 1} of "
                        f"arms[{a}] is {d[i, j]:.6g} from {what} of arms[{b}] at {short(pts[b][j].tolist())}, "
                        f"not more than r_a + r_b = {need:g}")

    in_arms_tables = True   # written as [[arms]] tables (K = 1 included)

    @property
    def n_arms(self) -> int:
        return len(self.arms)

    # what every arm shares (checked in __post_init__): the first arm's
    simulation, obstacles, polygons, walls, workspace = (
        property(lambda self, name=name: getattr(self.arms[0], name), doc=f"The arms' shared ``{name}``.")
        for name in SHARED)

    @property
    def control(self):
        """The shared control (arm 1's, whose gain is arm 1's own; ``max_length_speed`` that of
        the arms with prismatic joints, which alone hold it)."""
        from dataclasses import replace as _replace
        control = self.arms[0].control
        speeds = [sc.control.max_length_speed for sc in self.arms if sc.control.max_length_speed is not None]
        return _replace(control, max_length_speed=speeds[0]) if speeds and control.max_length_speed is None \
            else control

    def replace_arm(self, a: int, sc: Scenario) -> "ArmsScenario":
        arms = list(self.arms)
        arms[a] = sc
        return ArmsScenario(arms=tuple(arms), arm_beta=self.arm_beta, tables=self.tables, arm_range=self.arm_range)

    def replace(self, **changes) -> "ArmsScenario":
        """A copy with ``simulation``, ``control`` (its gain kept per arm), ``obstacles``,
        ``arms``, ``link_radii``, ``arm_beta`` or ``tables`` replaced, validated again."""
        from dataclasses import replace as _replace
        arms = list(changes.pop("arms", self.arms))
        shared = {k: changes.pop(k) for k in SHARED if k in changes}
        control = changes.pop("control", None)
        out = []
        for sc in arms:
            ch = dict(shared)
            if control is not None:   # the prismatic joints' limit only where there are some
                ch["control"] = _replace(control, gain=sc.control.gain,
                                         max_length_speed=control.max_length_speed if sc.arm.prismatic else None)
            out.append(sc.replace(**ch) if ch else sc)
        kw = dict(arms=tuple(out), arm_beta=self.arm_beta, tables=self.tables, arm_range=self.arm_range)
        kw.update(changes)
        return ArmsScenario(**kw)

    def to_dict(self) -> dict:
        """The nested tables of the scenario's file (what :func:`parse_arms` takes back)."""
        arms = []
        control = None
        for sc, r in zip(self.arms, self.link_radii):
            d = sc.to_dict()
            table = dict(d["arm"])
            table["link_radius"] = r
            table["gain"] = d["control"].pop("gain")
            table["landmarks"] = d["landmarks"]
            table["target"] = d["target"]
            arms.append(table)
            control = d["control"]
            sim, obs, ws = d["simulation"], d.get("obstacles"), d.get("workspace")
        speeds = [sc.control.max_length_speed for sc in self.arms if sc.control.max_length_speed is not None]
        if speeds:   # shared, held by the arms with prismatic joints (parse_arms)
            control["max_length_speed"] = speeds[0]
        control["arm_beta"] = self.arm_beta
        if math.isfinite(self.arm_range):
            control["arm_range"] = self.arm_range
        out = {"arms": arms, "control": control, "simulation": sim}
        if obs:
            out["obstacles"] = obs
        if ws:
            out["workspace"] = ws
        out.update(copy.deepcopy(self.tables))
        return out

    def to_toml(self) -> str:
        return toml_text(self.to_dict())


def is_arms_table(data) -> bool:
    """Whether parsed tables describe several arms (an ``arms`` array)."""
    return isinstance(data, dict) and "arms" in data


def _renamed(message: str, a: int) -> str:
    """A one-arm scenario's message with its fields named as the [[arms]] file names them."""
    p = f"arms[{a}]"
    message = message.replace("`arm.", f"`{p}.").replace("`control.gain", f"`{p}.gain")
    message = message.replace("`target", f"`{p}.target").replace("missing table `[target]`",
                                                                  f"missing table `[{p}.target]`")
    message = re.sub(r"`(LM\d+|a\d+|landmarks)", lambda m: f"`{p}.{m.group(1)}", message)
    return message.replace(" of the arm", f" of {p}").replace("the arm's", f"{p}'s")


def parse_arms(data: dict) -> ArmsScenario:
    """The :class:`ArmsScenario` of a file's parsed tables (see the module docstring)."""
    if "arm" in data:
        raise ScenarioError("`arm`: a scenario has either one [arm] or several [[arms]], not both")
    for key in ("landmarks", "target"):
        if key in data:
            raise ScenarioError(f"`{key}`: with [[arms]] each arm has its own ([[arms.landmarks]], [arms.target])")
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise ScenarioError(f"unknown key `{_key(unknown[0])}` (known: {', '.join(sorted(TOP_KEYS))})")
    for key in ("control", "simulation"):
        if key not in data:
            raise ScenarioError(f"missing table `[{key}]`")
    arms = data["arms"]
    if not isinstance(arms, list) or not arms:
        raise ScenarioError(f"`arms` must be a non-empty array of tables ([[arms]]), got {short(arms)}")
    control = data["control"]
    if not isinstance(control, dict):
        raise ScenarioError(f"`control` must be a table, got {short(control)}")
    control = dict(control)
    arm_beta = control.pop("arm_beta", DEFAULT_ARM_BETA)
    arm_range = control.pop("arm_range", math.inf)
    # the shared limit of prismatic joints: each arm that has some takes it (an all-revolute arm
    # would refuse it as one arm's file does); no arm with one is the one-arm error
    length_speed = control.pop("max_length_speed", None)
    scenarios = []
    for a, table in enumerate(arms):
        where = f"arms[{a}]"
        if not isinstance(table, dict):
            raise ScenarioError(f"`{where}` must be a table, got {short(table)}")
        unknown = sorted(set(table) - ARM_KEYS - ARMS_ONLY)
        if unknown:
            raise ScenarioError(f"unknown key `{where}.{_key(unknown[0])}` (known: "
                                f"{', '.join(sorted(ARM_KEYS | ARMS_ONLY))})")
        if "target" not in table:
            raise ScenarioError(f"missing table `[{where}.target]`")
        gain = table.get("gain", control.get("gain"))
        if gain is None:
            raise ScenarioError(f"missing key `{where}.gain` (or a shared `control.gain`)")
        one = {"arm": {k: v for k, v in table.items() if k in ARM_KEYS},
               "landmarks": table.get("landmarks", []), "target": table["target"],
               "control": {**control, "gain": gain}, "simulation": data["simulation"]}
        for key in ("obstacles", "workspace"):
            if key in data:
                one[key] = data[key]
        try:
            sc = parse(one)
            if length_speed is not None and sc.arm.prismatic:
                sc = sc.replace(control=replace(sc.control, max_length_speed=length_speed))
            scenarios.append(sc)
        except ScenarioError as e:
            raise ScenarioError(_renamed(str(e), a)) from None
    if length_speed is not None and not any(sc.arm.prismatic for sc in scenarios):
        raise ScenarioError(f"`control.max_length_speed` = {short(length_speed)} limits prismatic joints, and "
                            f"none of the {len(scenarios)} arms has one (`arms[k].joint_types`): remove it, or "
                            f"limit the revolute joints with `control.max_joint_speed`")
    return ArmsScenario(arms=tuple(scenarios), arm_beta=arm_beta,
                        tables={k: data[k] for k in EXTRA_TABLES if k in data},
                        arm_range=arm_range)


def two_arm_example(**simulation) -> ArmsScenario:
    """Two 3-link arms side by side, 3.5 apart: arm 1 reaches over to the right by a high
    landmark while arm 2 swings under it to the left (their paths cross): the example of the
    docs and tests (``armnav example --arms``)."""
    sim = {"t_final": 60.0, **simulation}
    arm = {"lengths": [1.0, 1.0, 1.0], "link1_limit": 0.2, "joint_max": 2.8, "link_radius": 0.1, "gain": 1.0}
    data = {
        "arms": [
            {**arm, "base": [0.0, 0.0], "initial_angles": [0.5, 0.6, 0.6],
             "landmarks": [{"center": [2.0, 2.2], "radius": 0.3, "eta": 0.1}],
             "target": {"center": [2.5, 1.4], "radius": 0.25, "eta": 0.1}},
            {**arm, "base": [3.5, 0.0], "initial_angles": [2.2, 1.2, 1.2],
             "target": {"center": [0.9, 0.5], "radius": 0.25, "eta": 0.1}},
        ],
        "control": {"xi": 0.01, "tau": 1e-4, "arm_beta": 0.01},
        "simulation": sim,
    }
    return parse_arms(data)


def three_arm_example(**simulation) -> ArmsScenario:
    """Three 3-link arms at the corners of a triangle: arms 1 and 2 cross as in
    :func:`two_arm_example` while arm 3, below them, swings from the left under arm 2's start
    to a target on the right (``armnav example --arms 3``, examples/three_arms.toml)."""
    two = two_arm_example(**simulation).to_dict()
    arm = {"lengths": [1.0, 1.0, 1.0], "link1_limit": 0.2, "joint_max": 2.8, "link_radius": 0.1, "gain": 1.0}
    two["arms"].append({**arm, "base": [1.75, -2.2], "initial_angles": [1.5, 1.0, 0.8],
                        "target": {"center": [3.1, -0.9], "radius": 0.25, "eta": 0.1}})
    return parse_arms(two)
