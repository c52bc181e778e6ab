"""Seeded, reproducible variations of a scenario: initial poses, landmark jitter, parameters.

Every random number is drawn in run order (as the runs are handed out, not all up front) from
one ``numpy.random.default_rng(seed)``: run i's values depend on the seed and on runs 0..i-1
only, never on who executes the runs or in which order they finish. So the same seed gives
the same variations (and the first k runs of a longer sweep are the runs of a shorter one).

A variation is a dict ``{column: value}``; :func:`apply` turns it into a scenario. Columns:

- ``initial_angles`` -> the initial state, one column per joint (``phi_i`` for a revolute joint,
  ``l_i`` for a prismatic one, MATH.md section 10): uniform inside the ranges of D, each angle
  range shrunk by ``angle_inset`` (rad) at both ends (theta + inset < phi_1 < pi - theta - inset,
  |phi_i| < phimax_i - inset), each length range by ``length_inset`` times its width
  (l_min + f (l_max - l_min) < l_i < l_max - f (l_max - l_min)); a prismatic joint's fixed angle
  is not varied;
- ``landmarks`` -> ``lm1_x, lm1_y, ..``: every landmark centre moved uniformly within a disk of
  radius ``landmark_jitter``; ``target`` -> ``target_x, target_y`` the same for the target;
- a parameter (``xi``, ``gain``, ``tau``, ``eta`` for every disk, ``eta_1 .. eta_h``,
  ``eta_target``, ``gain_1 .. gain_n`` for one joint's gain, e.g. a prismatic joint's, whose
  units differ) -> a column of that name, uniform (or log-uniform) in its range;
- ``attractor`` -> a column ``attractor``: one of ``attractors`` (default: every attractor the
  controller has, ``[control] attractor``), uniformly.

A draw whose scenario fails validation (out of reach, or Def. 3's ordering under rule
``paper``) is rejected and the whole run is drawn again.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..support import checks
from ..support.text import key, short
from ..support.errors import OrderingWarning, ScenarioError
from ..core.chain import state_names
from .schema import Scenario, expand, state_box

STRUCTURAL = ("initial_angles", "landmarks", "target")
CATEGORICAL = ("attractor",)
PARAMETERS = ("xi", "gain", "tau", "eta")
SHARED = ("xi", "tau", "attractor")   # one value for every arm of several (their shared [control])
MAX_TRIES = 1000          # draws per run before giving up on finding a valid scenario
DEFAULT_INSET = 0.05      # rad
# A fraction of a prismatic joint's range, not a length: the same inset means the same thing for
# a 0.1-long and a 10-long stroke, and the barrier tau / S of a length limit is scale-free only so.
DEFAULT_LENGTH_INSET = 0.05
DEFAULT_JITTER = 0.5      # length units


@dataclass(frozen=True)
class Range:
    """A closed interval to sample uniformly, or log-uniformly with ``log``."""

    low: float
    high: float
    log: bool = False

    @classmethod
    def parse(cls, where: str, value: Any) -> "Range":
        """``[low, high]`` or ``[low, high, "log"]``."""
        ok = isinstance(value, list) and len(value) in (2, 3) and all(
            checks.is_real(v) for v in value[:2])
        if ok and len(value) == 3 and value[2] != "log":
            ok = False
        if not ok:
            raise ScenarioError(f"`{where}` must be [low, high] or [low, high, \"log\"], got {short(value)}")
        low, high = (_float(f"{where}[{i}]", v) for i, v in enumerate(value[:2]))
        if not (math.isfinite(low) and math.isfinite(high) and 0 < low < high):
            raise ScenarioError(f"`{where}` must have finite 0 < low < high (every parameter is "
                                f"positive), got {short(value)}")
        return cls(low, high, len(value) == 3)

    def draw(self, rng: np.random.Generator) -> float:
        if self.log:
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        return float(rng.uniform(self.low, self.high))


def known_attractors() -> tuple[str, ...]:
    """The attractors the controller has (``[control] attractor``)."""
    from .schema import ATTRACTORS
    return tuple(ATTRACTORS)


def check_attractors(where: str, value: Any) -> tuple[str, ...]:
    """A non-empty list of known attractor names, without repeats."""
    known = known_attractors()
    if isinstance(value, str) or not isinstance(value, (list, tuple)) or not value \
            or not all(isinstance(v, str) for v in value) or len(set(value)) != len(value):
        raise ScenarioError(f"`{where}` must be a non-empty list of distinct names from "
                            f"{', '.join(known)}, got {short(value)}")
    for v in value:
        if v not in known:
            raise ScenarioError(f"`{where}` has unknown attractor {short(v)} (known: {', '.join(known)})")
    return tuple(value)


def parameter_names(scenario: Scenario) -> list[str]:
    """The parameters a sweep or a study can vary for this scenario. Of several arms: the
    shared ones, every arm's one-arm names (each applying to every arm that has it), and the
    same names with arm a's prefix ``arm<a>_`` (arm a alone); ``xi`` and ``tau`` are shared."""
    if several(scenario):
        own = [parameter_names(arm) for arm in scenario.arms]
        out = list(PARAMETERS)
        out += [k for k in dict.fromkeys(k for names in own for k in names) if k not in out]
        return out + [arm_prefix(a) + k for a, names in enumerate(own) for k in names if k not in SHARED]
    h = len(scenario.landmarks)
    return list(PARAMETERS) + [f"eta_{p}" for p in range(1, h + 1)] + ["eta_target"] + joint_gains(scenario)


def arm_values(values: dict, a: int) -> dict:
    """Arm a's share of the values of several arms: the shared ones (``xi``, ``tau``,
    ``attractor``: the arms' one [control]) and those with its prefix, the prefix dropped."""
    p = arm_prefix(a)
    out = {k: v for k, v in values.items() if k in SHARED}
    out.update((k[len(p):], v) for k, v in values.items() if k.startswith(p))
    return out


def joint_gains(scenario: Scenario) -> list[str]:
    """``gain_1 .. gain_n``: one joint's gain g_i (eq. 12), overriding ``gain`` for that joint."""
    return [f"gain_{i}" for i in range(1, scenario.arm.n + 1)]


_integer, _nonnegative, check_keys = checks.integer, checks.nonnegative, checks.check_keys
_float = checks.as_float


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep varies: the ``[sweep]`` table (read by ``armnav sweep``; every
    command checks it when it loads the file).

    Every random number is drawn up front from ``seed``, so the same table gives the same runs
    on any executor. Check it against a scenario with ``check``.

    Parameters
    ----------
    samples : int, default 100
        The number of runs. Constraint: >= 1.
    seed : int, default 0
        The seed of every random draw. Constraint: >= 0.
    vary : list of str, default ["initial_angles"]
        What to vary: ``"initial_angles"`` (uniform inside D), ``"landmarks"`` and
        ``"target"`` (centres jittered by ``landmark_jitter``), ``"attractor"`` (``[control]
        attractor`` drawn from ``attractors``: a categorical column, ``by_attractor`` in
        ``summary.json``), or a parameter with a range in ``ranges``: ``"xi"``, ``"gain"``,
        ``"tau"``, ``"eta"`` (every disk), ``"eta_1"`` .. ``"eta_h"``, ``"eta_target"``,
        ``"gain_1"`` .. ``"gain_n"`` (one joint's gain, overriding ``gain``). The
        first two are the axes of ``basin.png``.
        Constraint: non-empty, no name twice.
    angle_inset : number, default 0.05
        How far drawn initial angles keep from every joint limit. Unit: rad. Constraint: >= 0,
        leaving room in every joint's range.
    length_inset : number, default 0.05
        How far drawn initial lengths of prismatic joints keep from their ``length_limits``, as a
        fraction of each joint's range ``l_max - l_min``. Constraint: 0 <= length_inset < 0.5.
    landmark_jitter : number, default 0.5
        Landmark (and target) centres move uniformly within a disk of this radius. Unit: length.
        Constraint: >= 0; > 0 to vary landmarks or the target.
    ranges : table, default {}
        A ``[sweep.ranges]`` table: for each varied parameter, ``[low, high]`` (uniform) or
        ``[low, high, "log"]`` (log-uniform). Constraint: finite 0 < low < high.
    attractors : list of str, optional
        What ``vary = ["attractor", ..]`` draws from (default: every known attractor,
        ``"target"`` and ``"landmark"``). Constraint: a non-empty list of distinct known names.
    """

    samples: int = 100
    seed: int = 0
    vary: tuple[str, ...] = ("initial_angles",)
    angle_inset: float = DEFAULT_INSET
    length_inset: float = DEFAULT_LENGTH_INSET
    landmark_jitter: float = DEFAULT_JITTER
    ranges: dict = field(default_factory=dict)   # name -> Range
    attractors: tuple[str, ...] | None = None    # choices for "attractor" (None: all)

    KEYS = {"samples", "seed", "vary", "angle_inset", "length_inset", "landmark_jitter", "ranges", "attractors"}

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "samples", _integer("sweep.samples", self.samples, 1))
        set_(self, "seed", _integer("sweep.seed", self.seed, 0))
        vary = self.vary
        if isinstance(vary, str) or not isinstance(vary, (list, tuple)) or not vary \
                or not all(isinstance(v, str) for v in vary):
            raise ScenarioError(f"`sweep.vary` must be a non-empty list of names, got {short(vary)}")
        if len(set(vary)) != len(vary):
            raise ScenarioError(f"`sweep.vary` names a quantity twice: {short(list(vary))}")
        set_(self, "vary", tuple(vary))
        set_(self, "angle_inset", _nonnegative("sweep.angle_inset", self.angle_inset))
        set_(self, "length_inset", check_length_inset("sweep.length_inset", self.length_inset))
        set_(self, "landmark_jitter", _nonnegative("sweep.landmark_jitter", self.landmark_jitter))
        ranges = {}
        for name, r in dict(self.ranges).items():
            ranges[name] = r if isinstance(r, Range) else Range.parse(f"sweep.ranges.{name}", r)
        set_(self, "ranges", ranges)
        if self.attractors is not None:
            set_(self, "attractors", check_attractors("sweep.attractors", self.attractors))

    @property
    def attractor_choices(self) -> tuple[str, ...]:
        return self.attractors or known_attractors()

    @classmethod
    def from_table(cls, table: Any) -> "SweepSpec":
        table = dict(check_keys("sweep", table, cls.KEYS))
        if "ranges" in table and not isinstance(table["ranges"], dict):
            raise ScenarioError(f"`sweep.ranges` must be a table, got {short(table['ranges'])}")
        return cls(**table)

    def with_overrides(self, **changes) -> "SweepSpec":
        """A copy with the non-None keyword arguments replaced (the CLI's flags)."""
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    def check(self, scenario: Scenario) -> None:
        """Raise ScenarioError unless every name is known for this scenario and has what it needs."""
        if several(scenario):
            other = [v for v in self.vary if v != "initial_angles"]
            if other:
                raise ScenarioError(f"`sweep.vary`: a sweep of several arms ([[arms]]) varies every arm's pose "
                                    f"(\"initial_angles\") only yet, got {short(other[0])}")
            if self.ranges:
                raise ScenarioError(f"`sweep.ranges`: a sweep of several arms ([[arms]]) varies no parameter yet, "
                                    f"got {short(sorted(self.ranges))}")
            for a, arm in enumerate(scenario.arms):
                try:
                    state_bounds(arm, self.angle_inset, "sweep.angle_inset", self.length_inset)
                except ScenarioError as exc:
                    raise ScenarioError(f"{exc} of arms[{a}]") from None
            return
        params = parameter_names(scenario)
        for name in self.ranges:
            if name not in params:
                raise ScenarioError(f"unknown key `sweep.ranges.{key(name)}` (known: {', '.join(params)})")
        for name in self.vary:
            if name in STRUCTURAL or name in CATEGORICAL:
                continue
            if name not in params:
                raise ScenarioError(f"`sweep.vary` has unknown quantity {short(name)} (known: "
                                    f"{', '.join(STRUCTURAL + CATEGORICAL + tuple(params))})")
            if name not in self.ranges:
                raise ScenarioError(f"missing key `sweep.ranges.{name}`: {short(name)} is in `sweep.vary`")
        if "initial_angles" in self.vary:
            state_bounds(scenario, self.angle_inset, "sweep.angle_inset", self.length_inset)
        if ("landmarks" in self.vary and scenario.landmarks or "target" in self.vary) \
                and self.landmark_jitter == 0:
            raise ScenarioError("`sweep.landmark_jitter` must be > 0 to vary landmarks or the target, got 0.0")


def check_length_inset(where: str, value) -> float:
    """A fraction of a prismatic joint's range: 0 <= value < 0.5 (0.5 would leave no room)."""
    v = _nonnegative(where, value)
    if not v < 0.5:
        raise ScenarioError(f"`{where}` must be a fraction 0 <= f < 0.5 of each prismatic joint's range, "
                            f"got {short(value)}")
    return v


def state_bounds(scenario: Scenario, inset: float, where: str = "angle_inset",
                 length_inset: float = DEFAULT_LENGTH_INSET) -> np.ndarray:
    """(n, 2) low/high of each joint state inside D (:func:`armnav.scenario.schema.state_box`): an
    angle range shrunk by ``inset`` (rad) at both ends, a prismatic joint's length range by
    ``length_inset`` times its width."""
    bounds = state_box(scenario.arm)
    step = np.full(len(bounds), float(inset))
    pr = list(scenario.arm.prismatic)
    step[pr] = length_inset * (bounds[pr, 1] - bounds[pr, 0])
    out = bounds + np.stack([step, -step], axis=1)
    narrow = int(np.argmin(out[:, 1] - out[:, 0]))
    if not out[narrow, 1] > out[narrow, 0]:
        lo, hi = bounds[narrow]
        raise ScenarioError(f"`{where}` = {short(inset)} leaves no room for joint {narrow + 1}, whose range "
                            f"is ({lo:.6g}, {hi:.6g})")
    return out


def several(scenario) -> bool:
    """Whether ``scenario`` is written as ``[[arms]]`` tables (its columns then say which arm)."""
    return scenario.in_arms_tables


def arm_prefix(a: int) -> str:
    """The column prefix of arm a (0-based) in sweep.csv and trajectory.csv: ``arm1_``, ..."""
    return f"arm{a + 1}_"


def columns(scenario: Scenario, vary) -> list[str]:
    """The CSV columns of the varied values, in the order of ``vary`` (of several arms: every
    arm's pose, ``arm<a>_phi_i`` / ``arm<a>_l_i``)."""
    if several(scenario):
        return [arm_prefix(a) + c for a, arm in enumerate(scenario.arms) for c in columns(arm, vary)]
    out = []
    for name in vary:
        if name == "initial_angles":
            out += state_names(scenario.arm.chain.types)
        elif name == "landmarks":
            out += [f"lm{p + 1}_{a}" for p in range(len(scenario.landmarks)) for a in "xy"]
        elif name == "target":
            out += ["target_x", "target_y"]
        else:
            out.append(name)
    return out


def _jitter(rng, center, radius):
    r, a = radius * math.sqrt(rng.uniform()), rng.uniform(0.0, 2 * math.pi)
    return center[0] + r * math.cos(a), center[1] + r * math.sin(a)


def _draw_values(scenario: Scenario, spec: SweepSpec, rng, bounds) -> dict:
    if several(scenario):   # every arm's pose inside its own joint limits, arm by arm
        values = {}
        for a, (arm, b) in enumerate(zip(scenario.arms, bounds)):
            values.update({arm_prefix(a) + k: v for k, v in _draw_values(arm, spec, rng, b).items()})
        return values
    values = {}
    for name in spec.vary:
        if name == "initial_angles":
            q = rng.uniform(bounds[:, 0], bounds[:, 1])   # one call for every joint: revolute draws unchanged
            values.update(pose_values(q, scenario))
        elif name == "landmarks":
            for p, lm in enumerate(scenario.landmarks):
                x, y = _jitter(rng, lm.center, spec.landmark_jitter)
                values[f"lm{p + 1}_x"], values[f"lm{p + 1}_y"] = x, y
        elif name == "target":
            values["target_x"], values["target_y"] = _jitter(rng, scenario.target.center, spec.landmark_jitter)
        elif name == "attractor":
            choices = spec.attractor_choices
            values["attractor"] = choices[int(rng.integers(len(choices)))]
        else:
            values[name] = spec.ranges[name].draw(rng)
    return values


def apply(scenario: Scenario, values: dict) -> Scenario:
    """The scenario with the varied values of one run put in (validated again: of several arms,
    arms that overlap at the start are a ScenarioError, so a sweep draws again)."""
    if several(scenario):
        arms = []
        for a, arm in enumerate(scenario.arms):
            mine = arm_values(values, a)
            arms.append(apply(arm, mine) if mine else arm)
        return scenario.replace(arms=tuple(arms))
    arm, control = scenario.arm, scenario.control
    landmarks, target = list(scenario.landmarks), scenario.target
    n, h = arm.n, len(landmarks)
    names = state_names(arm.chain.types)
    if names[0] in values:
        pr = set(arm.prismatic)   # a prismatic joint's state is its length; its angle stays fixed
        q = [values[k] for k in names]
        arm = replace(arm, initial_angles=tuple(a if i in pr else v for i, (a, v) in enumerate(zip(arm.initial_angles, q))),
                      lengths=tuple(v if i in pr else a for i, (a, v) in enumerate(zip(arm.lengths, q))))
    for p in range(h):
        if f"lm{p + 1}_x" in values:
            landmarks[p] = replace(landmarks[p], center=(values[f"lm{p + 1}_x"], values[f"lm{p + 1}_y"]))
    if "target_x" in values:
        target = replace(target, center=(values["target_x"], values["target_y"]))
    if "eta" in values:
        landmarks = [replace(lm, eta=values["eta"]) for lm in landmarks]
        target = replace(target, eta=values["eta"])
    for p in range(h):
        if f"eta_{p + 1}" in values:
            landmarks[p] = replace(landmarks[p], eta=values[f"eta_{p + 1}"])
    if "eta_target" in values:
        target = replace(target, eta=values["eta_target"])
    control = replace(control, **{k: values[k] for k in ("xi", "gain", "tau") if k in values})
    own = [k for k in joint_gains(scenario) if k in values]
    if own:
        gains = list(expand(control.gain, n))
        for k in own:
            gains[int(k[5:]) - 1] = values[k]
        control = replace(control, gain=tuple(gains))
    if "attractor" in values and values["attractor"] != getattr(control, "attractor", "target"):
        control = replace(control, attractor=values["attractor"])
    return scenario.replace(arm=arm, landmarks=tuple(landmarks), target=target, control=control)


def _valid(scenario: Scenario, values: dict) -> Scenario | None:
    try:
        return with_values(scenario, values)
    except ScenarioError:
        return None


def with_values(scenario: Scenario, values: dict) -> Scenario:
    """:func:`apply` without the OrderingWarning: rule `reach` does not need Def. 3's ordering,
    and a sweep would otherwise warn once a run."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OrderingWarning)
        return apply(scenario, values)


def pose_values(pose, scenario: Scenario | None = None) -> dict:
    """A pose (the joint states q_1..q_n: ``phi_i``, or ``l_i`` for a prismatic joint of the
    scenario's arm; all angles without a scenario; of several arms every arm's states one
    after another, as ``arm<a>_phi_i``) as variation values."""
    names = _pose_names(scenario) if scenario is not None else [f"phi_{i + 1}" for i in range(len(pose))]
    return {k: float(v) for k, v in zip(names, pose)}


def _pose_names(scenario) -> list[str]:
    return columns(scenario, ("initial_angles",))


def initial_pose(scenario) -> tuple[float, ...]:
    """The scenario's own initial states (of several arms: every arm's, one after another)."""
    return tuple(float(v) for sc in scenario.arms for v in sc.arm.initial_state)


def draw(scenario: Scenario, spec: SweepSpec) -> list[tuple[dict, Scenario]]:
    """``spec.samples`` variations in run order: (values, scenario) for each run."""
    return list(iter_draws(scenario, spec))


def iter_draws(scenario: Scenario, spec: SweepSpec, samples: int | None = None):
    """The variations of :func:`draw`, one at a time, as the runs need them: a sweep of 10^9
    samples holds only the runs in flight. Same seed, same sequence as :func:`draw`. The spec
    is checked now, before the first variation is asked for."""
    spec.check(scenario)
    if "initial_angles" not in spec.vary:
        bounds = None
    elif several(scenario):
        bounds = [state_bounds(arm, spec.angle_inset, "sweep.angle_inset", spec.length_inset) for arm in scenario.arms]
    else:
        bounds = state_bounds(scenario, spec.angle_inset, "sweep.angle_inset", spec.length_inset)
    return _draws(scenario, spec, bounds, spec.samples if samples is None else samples)


def _draws(scenario, spec, bounds, samples):
    rng = np.random.default_rng(spec.seed)
    for run in range(samples):
        yield _draw_valid(scenario, spec, rng, bounds, f"run {run}")


def _draw_valid(scenario, spec, rng, bounds, what):
    for _ in range(MAX_TRIES):
        values = _draw_values(scenario, spec, rng, bounds)
        sc = _valid(scenario, values)
        if sc is not None:
            return values, sc
    why = "arms overlapping at the start, or reach" if several(scenario) else "reach, or Def. 3's ordering under rule " \
        f"{short(scenario.control.switching)}"
    raise ScenarioError(f"no valid scenario in {MAX_TRIES} draws for {what}: varying {short(list(spec.vary))} "
                        f"keeps breaking validation ({why})")


def random_poses(scenario: Scenario, count: int, seed, inset: float = DEFAULT_INSET,
                 where: str = "angle_inset", length_inset: float = DEFAULT_LENGTH_INSET) -> list[tuple[float, ...]]:
    """``count`` valid initial states of this scenario's arm (a prismatic joint's entry is its
    length; of several arms every arm's states one after another, the arms apart at the start),
    seeded (``seed``: anything ``default_rng`` takes, e.g. ``(7, 1)``)."""
    spec = SweepSpec(samples=1, vary=("initial_angles",), angle_inset=inset, length_inset=length_inset)
    if several(scenario):
        bounds = [state_bounds(arm, inset, where, length_inset) for arm in scenario.arms]
    else:
        bounds = state_bounds(scenario, inset, where, length_inset)
    rng = np.random.default_rng(seed)
    names = _pose_names(scenario)
    out = []
    for k in range(count):   # one validated draw per pose (not one per joint: a mix of draws may be invalid)
        values = _draw_valid(scenario, spec, rng, bounds, f"pose {k}")[0]
        out.append(tuple(values[name] for name in names))
    return out
