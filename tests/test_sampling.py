"""Seeded variations: reproducible, inside D, valid, and bad [sweep] tables named in one line."""

import math

import numpy as np
import pytest

import armnav
from armnav.scenario import sampling
from armnav.scenario.sampling import SweepSpec
from armnav.scenario.loading import load_scenario
from armnav.scenario.schema import Control


@pytest.fixture(scope="module")
def paper():
    return armnav.paper_example(t_final=1.0)


def test_same_seed_same_draws_and_prefix_stable(paper):
    spec = SweepSpec(samples=6, seed=4, vary=("initial_angles", "landmarks", "gain"), ranges={"gain": [0.02, 0.1]})
    a = [v for v, _ in sampling.draw(paper, spec)]
    b = [v for v, _ in sampling.draw(paper, spec)]
    assert a == b
    assert [v for v, _ in sampling.draw(paper, spec.with_overrides(samples=3))] == a[:3]
    assert [v for v, _ in sampling.draw(paper, spec.with_overrides(seed=5))] != a


def test_poses_inside_D_with_inset_and_scenarios_match(paper):
    inset = 0.1
    drawn = sampling.draw(paper, SweepSpec(samples=50, seed=1, angle_inset=inset))
    theta, jm = paper.arm.link1_limit, paper.arm.joint_max
    for values, sc in drawn:
        phi = np.array(sc.arm.initial_angles)
        assert list(phi) == [values[f"phi_{i + 1}"] for i in range(6)]
        assert theta + inset <= phi[0] <= math.pi - theta - inset
        assert np.all(np.abs(phi[1:]) <= jm - inset)
    # spread over the range, not stuck in a corner
    assert np.ptp([v["phi_2"] for v, _ in drawn]) > 0.6 * 2 * (jm - inset)


def test_landmark_jitter_within_radius_and_parameters_in_range(paper):
    spec = SweepSpec(samples=30, seed=2, vary=("landmarks", "target", "tau", "eta_3"), landmark_jitter=0.4,
                     ranges={"tau": [1e-6, 1e-4, "log"], "eta_3": [0.1, 1.0]})
    for values, sc in sampling.draw(paper, spec):
        for lm0, lm in zip(paper.landmarks, sc.landmarks):
            assert math.dist(lm0.center, lm.center) <= 0.4 + 1e-12
        assert math.dist(paper.target.center, sc.target.center) <= 0.4 + 1e-12
        assert 1e-6 <= sc.control.tau <= 1e-4 and sc.control.tau == values["tau"]
        assert sc.landmarks[2].eta == values["eta_3"] and sc.landmarks[0].eta == paper.landmarks[0].eta
        assert sc.arm.initial_angles == paper.arm.initial_angles


def test_paper_rule_draws_keep_the_ordering(paper):
    sc = paper.replace(control=Control(xi=0.001, gain=0.05, tau=1e-5, switching="paper"))
    for _, s in sampling.draw(sc, SweepSpec(samples=10, seed=0)):
        assert s.ordering_violation() is None


def test_random_poses_are_seeded():
    sc = armnav.paper_example()
    assert sampling.random_poses(sc, 3, (1, 0)) == sampling.random_poses(sc, 3, (1, 0))
    assert sampling.random_poses(sc, 3, (1, 0)) != sampling.random_poses(sc, 3, (1, 1))


@pytest.mark.parametrize("table, needle", [
    ({"samplez": 3}, "unknown key `sweep.samplez`"),
    ({"samples": 0}, "`sweep.samples` must be an integer >= 1, got 0"),
    ({"vary": "gain"}, "`sweep.vary` must be a non-empty list"),
    ({"vary": ["gain"]}, "missing key `sweep.ranges.gain`"),
    ({"vary": ["wobble"]}, "`sweep.vary` has unknown quantity 'wobble'"),
    ({"ranges": {"gain": [0.1, 0.01]}}, "`sweep.ranges.gain` must have finite 0 < low < high"),
    ({"ranges": {"gain": [0.01, 0.1, "lin"]}}, "`sweep.ranges.gain` must be [low, high]"),
    ({"ranges": {"speed": [1, 2]}}, "unknown key `sweep.ranges.speed`"),
    ({"angle_inset": 1.5}, "`sweep.angle_inset` = 1.5 leaves no room for joint 1"),
    ({"vary": ["landmarks"], "landmark_jitter": 0}, "`sweep.landmark_jitter` must be > 0"),
])
def test_bad_sweep_tables_name_the_key(paper, table, needle):
    with pytest.raises(armnav.ScenarioError) as e:
        SweepSpec.from_table(table).check(paper)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_sweep_and_tune_tables_do_not_break_loading(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(armnav.paper_example().to_toml() + '\n[sweep]\nsamples = 3\nvary = ["gain"]\n'
                 '[sweep.ranges]\ngain = [0.02, 0.1]\n\n[tune]\ntrials = 2\n')
    sc = load_scenario(p)
    assert sc.replace(tables={}) == armnav.paper_example()
    assert sc.tables == {"sweep": {"samples": 3, "vary": ["gain"], "ranges": {"gain": [0.02, 0.1]}},
                         "tune": {"trials": 2}}     # kept, for what armnav writes from it


def test_obstacle_benchmark_draws_the_library_poses():
    """benchmarks/obstacles.py takes its poses from sampling.random_poses (same seed, same poses)."""
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "obstacles.py"
    spec = importlib.util.spec_from_file_location("bench_obstacles", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    sc = bench.three_obstacles()
    scs = bench.random_poses(sc, 5, seed=3)
    assert [s.arm.initial_angles for s in scs] == sampling.random_poses(sc, 5, 3, 0.05)
    assert all(s.obstacles == sc.obstacles for s in scs)
