"""The numeric form of several arms: one :class:`~armnav.run.model.Model` per arm, whose obstacle
term ends with the other arms' points as disks (radius r_a + r_b, weight arm_beta; their
centres are written at every evaluation, :func:`armnav.terms.composite.positions`), and the
stacked arrays the composite's compiled functions take (:mod:`armnav.terms.composite`)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from .model import Geometry, Model, with_geometry
from ..terms import GEOMETRY_TERMS, MAX_TERMS, composite as _arms
from ..terms.compose import NPRM, mode_params
from ..terms.obstacles import moving_mask


@dataclass(frozen=True, eq=False)
class ArmsModel:
    """K arm models and the layout of their stacked arrays (``terms.arms``)."""

    models: tuple[Model, ...]
    static: tuple[int, ...]      # each arm's own obstacles (before the other arms' disks)
    bare: tuple[Model, ...] = ()   # each arm's model without the other arms' disks (its reports)
    arm_range: float = np.inf    # the pairs' range rho (MATH.md section 11; inf: none)

    @classmethod
    def from_scenario(cls, sc, terms=None) -> "ArmsModel":
        models, static, bare = [], [], []
        if any(Geometry.of(one) is not None for one in sc.arms):
            # one term set for every arm (an arm without self pairs has that term inactive): the
            # composite runs one composition for all arms, the geometric terms' (MATH.md section 12)
            terms = GEOMETRY_TERMS if terms is None else with_geometry(terms)
        for a, one in enumerate(sc.arms):
            m = Model.from_scenario(one, terms=terms)
            bare.append(m)
            centers, radii, betas = [m.obstacle_centers], [m.obstacle_radii], [m.obstacle_beta]
            for b, other in enumerate(sc.arms):
                if b == a:
                    continue
                pts = other.arm.chain.positions(other.arm.initial_state)
                centers.append(pts)
                radii.append(np.full(len(pts), sc.link_radii[a] + sc.link_radii[b]))
                betas.append(np.full(len(pts), sc.arm_beta))
            static.append(int(np.count_nonzero(~moving_mask(m))))   # its fixed obstacles come first
            models.append(replace(m, obstacle_centers=np.concatenate(centers).reshape(-1, 2),
                                  obstacle_radii=np.concatenate(radii), obstacle_beta=np.concatenate(betas)))
        return cls(models=tuple(models), static=tuple(static), bare=tuple(bare),
                   arm_range=float(sc.arm_range))

    @property
    def k(self) -> int:
        return len(self.models)

    @cached_property
    def sizes(self) -> np.ndarray:
        return np.array([m.n for m in self.models], np.int64)

    @cached_property
    def offsets(self) -> np.ndarray:
        """(K+1,) where each arm's states start in the stacked q."""
        return np.concatenate([[0], np.cumsum(self.sizes)])

    @property
    def n(self) -> int:
        return int(self.offsets[-1])

    def split(self, y: np.ndarray) -> list[np.ndarray]:
        """The stacked states (..., n) as each arm's (..., n_a)."""
        o = self.offsets
        return [y[..., o[a]:o[a + 1]] for a in range(self.k)]

    @cached_property
    def phi0(self) -> np.ndarray:
        return np.concatenate([m.phi0 for m in self.models])

    @cached_property
    def gain(self) -> np.ndarray:
        return np.concatenate([m.gain for m in self.models])

    @cached_property
    def vmax(self) -> np.ndarray | None:
        if all(m.vmax is None for m in self.models):
            return None
        return np.concatenate([np.full(m.n, np.inf) if m.vmax is None else m.vmax for m in self.models])

    @cached_property
    def fixed(self) -> np.ndarray:
        return np.concatenate([m.fixed for m in self.models])

    @cached_property
    def jt(self) -> np.ndarray:
        return np.concatenate([m.types for m in self.models]).astype(np.int64)

    @cached_property
    def _terms(self):
        tps, toffs = zip(*(m.term_params for m in self.models))
        return tps, toffs

    @cached_property
    def term_params(self) -> tuple[np.ndarray, np.ndarray]:
        """(tp, toff): every arm's term parameters one after another, then the composite's work
        region (prm's WORK; a fresh copy each time is taken by the callers that write the disks
        or the work: :meth:`fresh_terms`)."""
        tps, toffs = self._terms
        return np.concatenate(tps + (np.zeros(self._work_size),)), np.concatenate(toffs).astype(np.int64)

    @cached_property
    def _work_size(self) -> int:
        """The composite's work region after the arms' term parameters (``terms.composite.work_size``)."""
        ns = [m.n for m in self.models]
        return int(_arms.work_size(len(ns), sum(ns) + len(ns), max(ns) + 1))

    def fresh_terms(self) -> tuple[np.ndarray, np.ndarray]:
        tp, toff = self.term_params
        return tp.copy(), toff

    @cached_property
    def _prms(self) -> dict:
        return {}

    def prm(self, modes) -> np.ndarray:
        """The layout and every arm's mode scalars (``terms.arms``) for the modes (K,); made
        once per combination of modes (the compiled functions only read it)."""
        key = tuple(int(p) for p in modes)
        out = self._prms.get(key)
        if out is None:
            out = self._prms[key] = self._make_prm(key)
        return out

    def _make_prm(self, modes) -> np.ndarray:
        k = self.k
        tps, _ = self._terms
        out = np.zeros(_arms.HEAD + _arms.AB * k)
        out[0] = k
        out[_arms.RANGE] = self.arm_range
        out[_arms.WORK] = sum(tp.size for tp in tps)   # the work region: after every arm's terms
        q = p = t = 0
        for a, (m, mode) in enumerate(zip(self.models, modes)):
            b = _arms.HEAD + a * _arms.AB
            out[b + _arms.AN] = m.n
            out[b + _arms.AQ] = q
            out[b + _arms.AP] = p
            out[b + _arms.ATP] = t
            out[b + _arms.ATL] = tps[a].size
            out[b + _arms.ATO] = a * (MAX_TERMS + 1)
            out[b + _arms.AREV] = 1.0 if m.all_revolute else 0.0
            out[b + _arms.ADISK] = self.static[a]
            out[b + _arms.AMODE:b + _arms.AMODE + NPRM] = mode_params(m, int(mode))
            q += m.n
            p += m.n + 1
            t += tps[a].size
        return out

    def args(self, modes):
        """(prm, fixed, jt, tp, toff) for the compiled functions; tp a fresh copy."""
        tp, toff = self.fresh_terms()
        return self.prm(modes), self.fixed, self.jt, tp, toff

    def positions(self, y: np.ndarray) -> list[np.ndarray]:
        """Each arm's joint positions (..., n_a+1, 2) at the stacked states y (..., n)."""
        return [m.chain.positions(q) for m, q in zip(self.models, self.split(y))]

    @cached_property
    def time_breaks(self) -> np.ndarray | None:
        """The obstacles' knots where L depends on t (shared by every arm), or None."""
        found = [m.time_breaks for m in self.models if m.time_breaks is not None]
        return None if not found else np.unique(np.concatenate(found))

    @cached_property
    def math(self):
        """The composite's compiled functions (:mod:`armnav.terms.composite`) for the arms'
        terms and joint types: the package's, or a composite compiled for custom ones."""
        return self._built[0]

    @cached_property
    def kernel(self):
        """The Rodas4 kernel compiled for the composite (``integrators/_rodas_composite``)."""
        return self._built[1]

    @cached_property
    def _built(self):
        from ..integrators.kernels import build_composite
        m = self.models[0]   # every arm has the same terms and the joint types registered
        return build_composite(m.terms, m.joint_set)


def point_name(j: int, n: int) -> str:
    """What point j (0..n) of an n-link arm is, in a sentence: the base, joint j+1, the end effector."""
    return "the base" if j == 0 else ("the end effector" if j == n else f"joint {j + 1}")

