"""Reachability proofs of mixed chains (MATH.md section 10): a proof never calls a reachable disk
unreachable, checked against many sampled states of random mixed arms."""

from __future__ import annotations

import numpy as np
import pytest

import armnav
from armnav.studies import reachability
from armnav.support.errors import ScenarioError
from pathlib import Path


def _random_arm(rng, n):
    """A random mixed arm (at least one prismatic joint) as a scenario whose disks are trivial."""
    types = ["prismatic" if rng.uniform() < 0.5 else "revolute" for _ in range(n)]
    types[int(rng.integers(n))] = "prismatic"
    lengths, limits = [], []
    angles = [float(rng.uniform(0.6, 2.5))] + [float(rng.uniform(-1.5, 1.5)) for _ in range(n - 1)]
    for t in types:
        if t == "prismatic":
            lo = float(rng.uniform(0.5, 2.0))
            hi = lo + float(rng.uniform(0.3, 3.0))
            limits.append((lo, hi))
            lengths.append(float(rng.uniform(lo, hi)))
        else:
            lengths.append(float(rng.uniform(0.5, 3.0)))
    arm = armnav.Arm(base=(0.0, 0.0), lengths=tuple(lengths), initial_angles=tuple(angles), link1_limit=0.4,
                     joint_max=float(rng.uniform(1.6, 2.8)), joint_types=tuple(types), length_limits=tuple(limits))
    sc = armnav.paper_example(t_final=1.0)
    x = arm.chain.positions(np.array(arm.initial_state))[-1]
    target = armnav.Landmark(center=tuple(x), radius=0.5, eta=0.05)   # the initial point: in reach
    return sc.replace(arm=arm, landmarks=(), target=target)


def _samples(sc, rng, count):
    box = reachability.joint_box(sc)
    q = rng.uniform(box[:, 0], box[:, 1], (count, len(box)))
    corners = rng.integers(0, 2, (count // 4, len(box)))     # the box's faces and corners too
    q[: count // 4] = np.where(corners, box[:, 1], box[:, 0])
    return sc.arm.chain.positions(q)[:, -1]


@pytest.mark.parametrize("seed", range(6))
def test_bound_never_exceeds_the_true_distance_on_a_mixed_arm(seed):
    rng = np.random.default_rng(seed)
    sc = _random_arm(rng, int(rng.integers(1, 6)))
    chain, box = sc.arm.chain, reachability.joint_box(sc)
    width = box[:, 1] - box[:, 0]
    for w in (0.0, 0.05, 0.3, 1.0):
        for _ in range(15):
            mid = rng.uniform(box[:, 0], box[:, 1])
            b = np.stack([mid - w * width / 2, mid + w * width / 2], axis=1)
            c = rng.uniform(-8, 8, 2)
            bound = reachability._bound_gap(b[None], chain, c)[0]
            s = rng.uniform(b[:, 0], b[:, 1], (3000, len(mid)))
            s[:500] = np.where(rng.integers(0, 2, (500, len(mid))), b[:, 1], b[:, 0])
            s[0] = mid
            true = np.min(np.hypot(*(chain.positions(s)[:, -1] - c).T))
            assert bound <= true + 1e-9
            if w == 0.0:
                assert bound == pytest.approx(true, abs=1e-9)


@pytest.mark.slow
def test_no_disk_proven_unreachable_is_entered_by_a_sampled_state():
    rng = np.random.default_rng(11)
    proven = reached = 0
    for trial in range(40):
        sc = _random_arm(rng, int(rng.integers(1, 6)))
        x = _samples(sc, rng, 20_000)
        reach = float(np.sum(sc.arm.max_lengths()))
        for _ in range(4):
            c, r = rng.uniform(-reach, reach, 2), float(rng.uniform(0.05, 0.6))
            verdict = reachability.prove_unreachable(sc, c, r, max_boxes=20_000)
            inside = np.hypot(*(x - c).T) < r
            if verdict is True:
                proven += 1
                assert not np.any(inside), (trial, c, r)
            if verdict is False or np.any(inside):
                assert verdict is not True
            if verdict is False:
                reached += 1
    assert proven >= 20 and reached >= 10      # the check has teeth: both verdicts occur often


def test_witness_of_a_mixed_arm_is_a_state_inside_d_reaching_the_disk():
    rng = np.random.default_rng(5)
    for _ in range(10):
        sc = _random_arm(rng, int(rng.integers(2, 6)))
        box = reachability.joint_box(sc)
        q = rng.uniform(box[:, 0] + 0.1 * (box[:, 1] - box[:, 0]), box[:, 1] - 0.1 * (box[:, 1] - box[:, 0]))
        c = sc.arm.chain.positions(q)[-1]
        pose = reachability.witness(sc, c, 0.3)
        assert pose is not None
        assert np.all(pose > box[:, 0]) and np.all(pose < box[:, 1])
        assert np.hypot(*(sc.arm.chain.positions(pose)[-1] - c)) < 0.15
        assert reachability.classify(sc, c, 0.3).verdict == "reachable"


def test_an_unreachable_landmark_of_a_prismatic_scenario_is_refused_before_the_run():
    from pathlib import Path
    sc = armnav.load_scenario(Path(__file__).parents[1] / "examples" / "prismatic.toml")
    reachability.require_reachable(sc)
    low = sc.replace(landmarks=(armnav.Landmark(center=(5.0, -15.0), radius=0.5, eta=0.05),) + sc.landmarks[1:])
    with pytest.raises(ScenarioError, match="cannot be reached within the joint limits") as err:
        reachability.require_reachable(low)
    assert "\n" not in str(err.value) and "l_min_i <= l_i <= l_max_i" in str(err.value)


def _prismatic_example(t_final):
    import dataclasses
    from pathlib import Path
    sc = armnav.load_scenario(Path(__file__).parents[1] / "examples" / "prismatic.toml")
    return sc.replace(simulation=dataclasses.replace(sc.simulation, t_final=t_final))


@pytest.mark.slow
def test_plan_searches_a_mixed_arm_with_end_effector_landmarks():
    sc = _prismatic_example(20.0)
    p = armnav.plan(sc, budget_s=60.0, max_trials=4)
    assert not p.reached and len(p.summary()["attempts"]) >= 2   # 20 s is too short to reach the target
    # every automatic landmark tried is a point the end effector can reach (the box's states)
    from armnav.studies.plan import _Search, PlanOptions
    search = _Search(sc, PlanOptions(budget_s=5.0, seed=1), lambda: 0.0)
    part = search.parts[0]   # the search's record of the (one) arm
    r = armnav.simulate(sc)
    radius = part.auto_radii[0]
    cands = part.candidates(sc, r, 0, radius, search.room(sc, 0))
    assert cands
    box = reachability.joint_box(sc)
    assert np.all(part.box[:, 0] >= box[:, 0]) and np.all(part.box[:, 1] <= box[:, 1])
    reach_max = float(np.sum(sc.arm.max_lengths()))
    for centres in cands:
        assert np.all(np.hypot(*(np.asarray(centres) - np.array(sc.arm.base)).T) < reach_max - radius)


@pytest.mark.slow
def test_plan_refuses_an_unreachable_landmark_of_a_mixed_arm():
    sc = _prismatic_example(20.0)
    low = sc.replace(landmarks=(armnav.Landmark(center=(5.0, -15.0), radius=0.5, eta=0.05),) + sc.landmarks[1:])
    with pytest.raises(ScenarioError, match="cannot be reached within the joint limits"):
        armnav.plan(low, budget_s=5.0, max_trials=1)


def test_comfortable_poses_rank_lengths_on_the_angles_scale():
    """A prismatic joint's distance to its limits is counted on the angles' scale (its stroke as
    pi, scenario.state_scale), not in raw length units: with a long stroke (2..60) the poses come
    farthest from the limits first on that one scale, and are distinct on it."""
    import dataclasses

    import numpy as np

    from armnav.studies.reachability import _inside, comfortable_poses, joint_box
    from armnav.scenario.schema import state_scale
    sc = armnav.load_scenario(Path(__file__).parents[1] / "examples" / "prismatic.toml")
    sc = sc.replace(arm=dataclasses.replace(sc.arm, length_limits=((2.0, 60.0),)))
    box = _inside(joint_box(sc), 1e-3)
    lo, hi = box.T
    unit = state_scale(joint_box(sc), sc.arm.chain.prismatic)
    assert unit[-1] == pytest.approx(58.0 / np.pi) and np.all(unit[:-1] == 1.0)
    for disk in list(sc.landmarks) + [sc.target]:
        poses = comfortable_poses(sc, disk.center, disk.radius, count=3)
        assert poses
        margin = [float(np.min(np.minimum(q - lo, hi - q) / unit)) for q in poses]
        assert margin == sorted(margin, reverse=True), (disk.center, margin)
        for i, a in enumerate(poses):
            for b in poses[:i]:
                assert np.max(np.abs(a - b) / unit) >= 0.3
