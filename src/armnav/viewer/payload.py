"""What the player draws: a run subsampled to frames, as JSON-ready data.

The player (the `armnav view` page and report.html) shows a run at frames evenly spaced in
*display* time u in [0, 1]. Display time maps to simulated time by the animation's own
:class:`~armnav.present.animation.TimeWarp` (:func:`~armnav.present.animation.choose_warp`: linear through the
fast start, logarithmic over the slow end), so the time slider has the scale of `--animate`.
Poses come from the run's dense output (``Result.at``), joint positions from
:mod:`armnav.core.kinematics`, L_p from :mod:`armnav.core.lyapunov`: nothing here has math of its own.
"""

from __future__ import annotations

import bisect
import json
import math

import numpy as np

from ..present.animation import DURATION, _nice_ticks, choose_warp
from ..core.lyapunov import lyapunov_many
from ..core.clearance import track
from ..run.model import Model
from ..run.outcome import _margins_all

MAX_FRAMES = 400          # frames of a run sent to the page (the GIF has 150)
MAX_COORDINATES = 120_000  # numbers per run in the per-frame arrays (angles, joint positions): ~1 MB of JSON
MIN_FRAMES = 2


def frame_count(n_links: int, requested: int | None = None) -> int:
    """How many frames to send for an n-link arm: ``requested`` (default MAX_FRAMES), capped so
    that frames x (n angles + 2(n+1) joint coordinates) stay under MAX_COORDINATES (but at
    least 2 frames)."""
    want = MAX_FRAMES if requested is None else int(requested)
    cap = MAX_COORDINATES // (3 * n_links + 2)
    return max(MIN_FRAMES, min(want, cap))


def joint_stride(n_links: int, frames: int) -> int:
    """Every how many joints ``joint_positions`` lists (1: all): an arm so long that even
    MIN_FRAMES frames of all its joints would pass the budget is drawn through every k-th joint
    (and the end effector), at far below a pixel per link."""
    budget = max(MAX_COORDINATES - frames * n_links, MAX_COORDINATES // 3)   # what the angles leave
    points = max(2, budget // (2 * frames))
    return max(1, -(-n_links // (points - 1)))


def _round(a, decimals: int) -> list:
    return np.round(np.asarray(a, float), decimals).tolist()


def _sig(values, digits: int = 5) -> list:
    """Values rounded to ``digits`` significant digits (L_p spans many decades)."""
    return [float(f"{v:.{digits}g}") if math.isfinite(v) else None for v in map(float, values)]


def run_payload(result, *, frames: int | None = None, warnings=()) -> dict:
    """The run as the player needs it. Arrays are per frame k (``frames`` of them, see
    :func:`frame_count`): ``u`` (display time), ``t``, ``mode``, ``angles`` (n per frame),
    ``end_effector`` ([x, y]), ``joint_positions`` (x_0, y_0, ..., x_n, y_n: base to end
    effector; every ``joint_stride``-th joint of an arm too long for the budget, see
    :func:`joint_stride`), ``lyapunov`` (L_p of the active mode), ``margin`` (min_k S_k) and, with obstacles,
    ``clearance`` (and ``clearance_min``: the run's own minimum clearance, ``value``, where it
    falls, ``t`` and ``u``, maybe between frames). Positions are rounded to ~1e-4 of the arm's length (a hundredth of a pixel), angles to 1e-6 rad.
    ``obstacle_centers`` (per frame, [x, y] of every obstacle) when an obstacle moves.
    ``summary`` is ``Result.summary()`` unrounded; ``time_scale`` describes the warp
    (``ticks``: [u, label] pairs) and ``switch_u`` places the switches on it.

    A run of several arms (an :class:`~armnav.run.arms_result.ArmsResult`) has ``n_arms`` and
    ``arms``: every arm's per-frame arrays as above (its ``lyapunov`` is its L_a, and with its
    ``margin`` and ``clearance`` taken at the run's last sample before each frame: they
    belong to the composite run, not to the arm alone), beside the composite ``lyapunov``
    (L) and ``arm_clearance`` (and ``arm_clearance_min``) at the top level.
    """
    sc = result.scenario
    several = result.in_arms_tables
    records = list(result.arms)
    warp = choose_warp(result)
    count = frame_count(sum(r.scenario.arm.n for r in records), frames)
    u = np.linspace(0.0, 1.0, count)
    t = np.minimum(warp(u), warp.t_end)
    t[-1] = warp.t_end
    ticks = _nice_ticks(warp)
    switches = [s for r in records for s in r.switch_times]
    out = {
        "status": result.status,
        "message": result.message,
        "switch_times": [float(s) for s in switches],
        "summary": result.summary(),
        "warnings": [str(w) for w in warnings],
        "frames": count,
        "u": _round(u, 6),
        "t": _sig(t, 10),
        "time_scale": {
            "t_end": float(warp.t_end),
            "t_linear": None if warp.t_linear is None else float(warp.t_linear),
            "share": float(warp.share),
            "describe": warp.describe(),
            "ticks": [[float(warp.inverse(v)), f"{v:.3g}"] for v in ticks],
        },
        "switch_u": [float(warp.inverse(s)) for s in switches],
        "duration": DURATION,
        "scenario": sc.to_dict(),
    }
    if not several:
        out.update(_arm_frames(result, warp, t, count, exact=True))
        return out
    k = _earlier(result.t, t)
    out["n_arms"] = result.n_arms
    out["lyapunov"] = _sig(result.lyapunov[k], 5)
    out["arm_clearance"] = _sig(result.arm_clearance[k], 4)
    where = result.arm_clearance_at
    out["arm_clearance_min"] = None if not where else {"t": float(where["t"]), "u": float(warp.inverse(where["t"])),
                                                        "value": float(result.min_arm_clearance)}
    out["arms"] = []
    for r in records:
        arm = _arm_frames(r, warp, t, count, exact=False)
        arm.update(status=r.status, message=r.message, switch_times=[float(s) for s in r.switch_times],
                   switch_u=[float(warp.inverse(s)) for s in r.switch_times], scenario=r.scenario.to_dict())
        out["arms"].append(arm)
    out["obstacle_centers"] = out["arms"][0]["obstacle_centers"]   # shared by every arm
    return out


def _earlier(samples, t) -> np.ndarray:
    """Per frame time, the run's last sample at or before it."""
    return np.clip(np.searchsorted(samples, t, side="right") - 1, 0, len(samples) - 1)


def _arm_frames(result, warp, t, count, *, exact: bool) -> dict:
    """One arm's per-frame arrays (see :func:`run_payload`). ``exact``: L_p and the margin
    computed at the frames (one arm alone); else the record's own at the last sample before."""
    sc = result.scenario
    arm = sc.arm
    phi = result.at(t)
    switches = sorted(result.switch_times)
    mode = np.array([1 + bisect.bisect_right(switches, float(tk)) for tk in t])
    mode = np.minimum(mode, len(sc.landmarks) + 1)
    lengths = np.array(arm.max_lengths(), float)   # a prismatic link at its longest: the scale
    points = arm.chain.positions(phi)                                 # (frames, n+1, 2), any joint types
    stride = joint_stride(arm.n, count)
    drawn = np.unique(np.r_[np.arange(0, arm.n + 1, stride), arm.n])     # base .. end effector
    k = _earlier(result.t, t)
    if exact:
        model = Model.from_scenario(sc)
        lyap = lyapunov_many(model, mode, phi, t)   # t: where a moving obstacle is
        margin = _margins_all(model, phi)
    else:
        lyap, margin = result.lyapunov[k], result.margin[k]
    total = float(np.sum(lengths))
    decimals = max(0, int(math.ceil(-math.log10(total * 1e-4))))
    clearance = None
    if result.clearance is not None and len(result.clearance):
        # the clearance is known at the run's samples; frames take the nearest earlier one
        clearance = _sig(result.clearance[k], 4)
    closest = None
    if result.min_clearance is not None:
        # the run's own minimum, which may fall between frames: the plot shows and marks it
        t_min = float(result.t[int(np.argmin(result.clearance))]) if result.clearance is not None \
            and len(result.clearance) else 0.0
        closest = {"t": t_min, "u": float(warp.inverse(t_min)), "value": float(result.min_clearance)}
    stall_t = None if result.stall is None else float(result.stall["t"])
    return {
        "n_links": arm.n,
        "n_landmarks": len(sc.landmarks),
        "mode": mode.tolist(),
        "angles": _round(phi, 6),
        "end_effector": _round(points[:, -1, :], decimals),
        "joint_positions": _round(points[:, drawn, :].reshape(count, -1), decimals),
        "joint_stride": stride,
        "lyapunov": _sig(lyap, 5),
        "margin": _sig(margin, 5),
        "clearance": clearance,
        "clearance_min": closest,
        "time_to_target": None if result.time_to_target is None else float(result.time_to_target),
        "stall_t": stall_t,
        # per frame, every obstacle's centre [x, y] when one moves (MATH.md section 11), else null
        "obstacle_centers": (_round(track(sc.obstacles, t), decimals)
                             if any(ob.moving for ob in sc.obstacles) else None),
    }


def to_json(obj) -> str:
    """Compact, strict JSON (no NaN: non-finite numbers become null, as in every file armnav
    writes: :func:`armnav.support.strict_json.dumps`)."""
    try:   # the common case, fast: nothing non-finite anywhere
        return json.dumps(obj, separators=(",", ":"), allow_nan=False)
    except ValueError:   # rare (a NaN in a summary): clean the whole tree
        from ..support.strict_json import dumps
        return dumps(obj, separators=(",", ":"))
