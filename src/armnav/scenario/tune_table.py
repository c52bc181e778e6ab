"""The ``[tune]`` table: what ``armnav tune`` searches (checked by every command that loads
the file, used by :mod:`armnav.studies.tune`)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from ..support import checks
from . import sampling
from ..support.errors import ScenarioError
from .sampling import _integer
from ..support.text import key, short

MAX_POSES = 10_000
DEFAULT_RANGES = {"xi": [1e-4, 1e-1], "gain": [0.025, 0.1], "tau": [1e-6, 1e-4], "eta": [1e-3, 1.0]}


@dataclass(frozen=True)
class TuneSpec:
    """What ``armnav tune`` searches: the ``[tune]`` table (checked by every command
    that loads the file, used by ``tune``).

    Parameters
    ----------
    trials : int, default 30
        Trials to run now (a resumed study adds them). Constraint: >= 0.
    seed : int, default 0
        Seeds the sampler (TPE) and the initial poses. Constraint: >= 0.
    poses : int, default 5
        Initial poses each trial is scored on: the scenario's own and poses - 1 random valid
        ones. Constraint: >= 1.
    eval_poses : int, default 20
        Fresh random poses on which the report compares the start and the best.
        Constraint: >= 1.
    min_margin : number, default 0.01
        A pose succeeds only if its smallest joint-limit margin min_k S_k stays at least this.
        Unit: rad. Constraint: >= 0 and below ``angle_inset``.
    angle_inset : number, default 0.05
        How far random poses keep from every joint limit. Unit: rad. A prismatic joint's random
        lengths keep 5% of its range, or this many length units if more (at most 45% of the
        range), from its limits. Constraint: >= 0.
    t_final : number, optional
        The length of each run (default: the scenario's ``[simulation] t_final``).
        Unit: time.
    study : str, default "armnav"
        The study's name in the storage. Constraint: non-empty.
    ranges : table, default {}
        A ``[tune.ranges]`` table: for ``xi``, ``gain``, ``tau``, ``eta`` (every disk) and
        ``eta_1`` .. ``eta_h``, ``eta_target`` (overriding ``eta``), ``gain_1`` .. ``gain_n``
        (one joint's gain, overriding ``gain``: tuned only when given), ``[low, high]``
        (searched log-uniformly) or a number (fixed). Defaults: xi [1e-4, 0.1], gain
        [0.025, 0.1], tau [1e-6, 1e-4], eta [1e-3, 1]. Of several arms (``[[arms]]``) ``xi``
        and ``tau`` are shared and every arm's gain and etas are its own parameters
        (``arm1_gain``, ``arm2_eta_target``, ...), each searched in the range of the name
        without the prefix, or in ``arm<a>_gain`` etc. when given. Constraint: 0 < low < high.
    attractor : str or list of str, optional
        One attractor name fixes ``[control] attractor`` for every trial; a list makes it a
        categorical parameter the study chooses (default: the scenario's own attractor).
        Constraint: known names (``"target"``, ``"landmark"``), no name twice.
    """

    trials: int = 30
    seed: int = 0
    poses: int = 5
    eval_poses: int = 20
    min_margin: float = 0.01
    angle_inset: float = sampling.DEFAULT_INSET
    t_final: float | None = None
    study: str = "armnav"
    ranges: dict = field(default_factory=dict)
    attractor: str | tuple[str, ...] | None = None   # fixed, a choice for the study, or the scenario's

    KEYS = {"trials", "seed", "poses", "eval_poses", "min_margin", "angle_inset", "t_final", "study", "ranges",
            "attractor"}

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "trials", _integer("tune.trials", self.trials, 0))
        set_(self, "seed", _integer("tune.seed", self.seed, 0))
        set_(self, "poses", _integer("tune.poses", self.poses, 1))
        set_(self, "eval_poses", _integer("tune.eval_poses", self.eval_poses, 1))
        for name in ("poses", "eval_poses"):   # drawn up front and run for every trial
            if getattr(self, name) > MAX_POSES:
                raise ScenarioError(f"`tune.{name}` must be <= {MAX_POSES} (every trial runs each pose), "
                                    f"got {getattr(self, name)}")
        set_(self, "min_margin", checks.number("tune.min_margin", self.min_margin))
        set_(self, "angle_inset", checks.number("tune.angle_inset", self.angle_inset))
        if self.min_margin < 0 or 0 < self.angle_inset <= self.min_margin:
            raise ScenarioError(f"`tune.min_margin` must be >= 0 and below `tune.angle_inset` = "
                                f"{short(self.angle_inset)} (random poses start that close to a limit), "
                                f"got {short(self.min_margin)}")
        if self.t_final is not None:
            set_(self, "t_final", checks.positive("tune.t_final", self.t_final))
        if not isinstance(self.study, str) or not self.study:
            raise ScenarioError(f"`tune.study` must be a non-empty string, got {short(self.study)}")
        if not isinstance(self.ranges, dict):
            raise ScenarioError(f"`tune.ranges` must be a table, got {short(self.ranges)}")
        ranges = {}
        for name, r in {**DEFAULT_RANGES, **self.ranges}.items():
            where = f"tune.ranges.{name}"
            if isinstance(r, (list, tuple)):
                rg = sampling.Range.parse(where, list(r))
                ranges[name] = (rg.low, rg.high)
            else:
                ranges[name] = checks.positive(where, r)
        set_(self, "ranges", ranges)
        if self.attractor is not None:
            value = [self.attractor] if isinstance(self.attractor, str) else self.attractor
            set_(self, "attractor", sampling.check_attractors("tune.attractor", value))

    def attractors(self, scenario) -> tuple[str, ...]:
        """The attractors a study chooses among (one: fixed)."""
        return self.attractor or (getattr(scenario.control, "attractor", "target"),)

    @classmethod
    def from_table(cls, table: Any) -> "TuneSpec":
        return cls(**sampling.check_keys("tune", table, cls.KEYS))

    def with_overrides(self, **changes) -> "TuneSpec":
        return replace(self, **{k: v for k, v in changes.items() if v is not None})

    def space(self, scenario) -> dict:
        """Every tuned parameter of this scenario -> (low, high) or a fixed number (one arm's
        names for K = 1, its ``[[arms]]`` form included)."""
        scenario = scenario.arms[0] if scenario.n_arms == 1 else scenario
        known = sampling.parameter_names(scenario)
        for name in self.ranges:
            if name not in known:
                raise ScenarioError(f"unknown key `tune.ranges.{key(name)}` (known: {', '.join(known)})")
        if scenario.n_arms == 1:
            return _one_space(scenario, self.ranges)
        # several arms: xi and tau shared; each arm's gain and etas its own parameters, searched in
        # the range of the unprefixed name unless an ``arm<a>_`` name gives that arm its own
        out = {k: self.ranges[k] for k in ("xi", "tau")}
        for a, arm in enumerate(scenario.arms):
            p = sampling.arm_prefix(a)
            own = {k[len(p):]: v for k, v in self.ranges.items() if k.startswith(p)}
            ranges = {k: v for k, v in self.ranges.items() if not k.startswith("arm")}
            if "eta" in own:   # the arm's own eta beats the shared per-disk names
                ranges = {k: v for k, v in ranges.items() if not k.startswith("eta_")}
            out.update((p + k, v) for k, v in _one_space(arm, {**ranges, **own}).items()
                       if k not in sampling.SHARED)
        return out


def _one_space(scenario, ranges: dict) -> dict:
    """One arm's tuned parameters -> (low, high) or a fixed number, from the checked ranges."""
    h = len(scenario.landmarks)
    out = {k: ranges[k] for k in ("xi", "gain", "tau")}
    for name in [f"eta_{p}" for p in range(1, h + 1)] + ["eta_target"]:
        out[name] = ranges.get(name, ranges["eta"])
    # one joint's own gain (e.g. a prismatic joint's, in other units) only when asked for
    out.update({k: ranges[k] for k in sampling.joint_gains(scenario) if k in ranges})
    return out
