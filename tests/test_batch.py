"""simulate_many: the same results as simulate, in order, on one or more processes."""

import numpy as np
import pytest

import armnav
from armnav.scenario.families import paper_like


@pytest.fixture(scope="module")
def scenarios():
    return paper_like(np.random.default_rng(5), 6, t_final=20.0)


def _same(a, b):
    assert a.status == b.status and a.message == b.message
    assert a.switch_times == b.switch_times
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.angles, b.angles)


@pytest.mark.parametrize("workers", [1, 2])
def test_results_in_order_and_equal_to_simulate(scenarios, workers):
    out = armnav.simulate_many(scenarios, workers=workers)
    assert len(out) == len(scenarios)
    for sc, r in zip(scenarios, out):
        assert r.scenario == sc
        _same(r, armnav.simulate(sc))


def test_keyword_arguments_reach_every_run(scenarios):
    out = armnav.simulate_many(scenarios[:3], workers=2, t_final=0.5, method="scipy")
    assert all(r.method == "scipy" and r.t[-1] == pytest.approx(0.5) for r in out)


def test_empty_and_bad_workers(scenarios):
    assert armnav.simulate_many([]) == []
    with pytest.raises(ValueError, match="workers"):
        armnav.simulate_many(scenarios, workers=0)
