"""armnav.studies.executor on its own: tasks that compute nothing of armnav's (quick, no compiling)."""

from __future__ import annotations

import os
import time

import pytest

from armnav.studies import executor

PARENT = os.getpid()


def square_all(chunk):
    return [x * x for x in chunk]


def die_or_wait(chunk):
    if chunk == ["die"] and os.getpid() != PARENT:
        os._exit(3)
    if chunk == ["slow"]:
        time.sleep(1.0)   # the parent's own chunk (from the back): the worker takes "die" meanwhile
    return chunk


def fail(chunk):
    raise ValueError(f"bad chunk {chunk}")


def stream_task(chunk, max_wall_s):
    return [(x, max_wall_s) for x in chunk]


def test_split_keeps_order_and_bounds_the_chunk_count():
    items = list(range(100))
    parts = executor.split(items, 2)
    assert [x for p in parts for x in p] == items and len(parts) <= 32
    assert executor.split([], 4) == []


@pytest.mark.process
def test_map_chunks_in_order_on_processes():
    chunks = [list(range(i, i + 3)) for i in range(0, 30, 3)]
    assert executor.map_chunks(square_all, chunks, 2) == [square_all(c) for c in chunks]
    assert executor.map_chunks(square_all, chunks, 1) == [square_all(c) for c in chunks]


@pytest.mark.process
@pytest.mark.skipif(not executor.forks(), reason="the worker-death bookkeeping is the fork path's")
def test_a_dead_worker_leaves_a_marker_in_its_chunks_place():
    out = executor.map_chunks(die_or_wait, [["die"], ["slow"]], 2)
    assert isinstance(out[0], executor.WorkerDied) and out[0].exit_codes == [3]
    assert out[1] == ["slow"]


@pytest.mark.process
def test_a_task_that_raises_raises_here():
    with pytest.raises(ValueError, match="bad chunk"):
        executor.map_chunks(fail, [[1], [2], [3]], 2)


def test_wall_budget_is_a_backstop_after_max_wall_s():
    assert executor.backstop_seconds(0.2) > 0.2 and executor.backstop_seconds(100.0) <= 101.0
    start = time.perf_counter()
    with pytest.raises(executor.RunTimeout, match=r"longer than 0.2 s of wall clock \(`max_wall_s`\)"):
        with executor.wall_budget(0.2):
            while time.perf_counter() - start < 10:
                time.sleep(0.01)
    assert executor.backstop_seconds(0.2) <= time.perf_counter() - start < 5
    with executor.wall_budget(None):   # no budget: nothing happens
        time.sleep(0.01)


def test_streaming_executor_gives_every_item_its_budget():
    with executor.open_executor(stream_task, None, 1, max_wall_s=3.0) as ex:
        assert ex.run_all(range(7), chunk_size=2) == [(x, 3.0) for x in range(7)]


@pytest.mark.parametrize("kw, message", [
    ({"workers": 0}, "`workers` must be an integer >= 1, got 0"),
    ({"workers": True}, "`workers` must be an integer >= 1, got True"),
    ({"max_wall_s": -1.0}, "`max_wall_s` must be None or in (0, 1e+07] seconds, got -1.0"),
    ({"max_wall_s": float("nan")}, "`max_wall_s` must be None or in (0, 1e+07] seconds, got nan"),
])
def test_open_executor_checks_before_any_process_starts(kw, message):
    from armnav.support.errors import ScenarioError
    with pytest.raises(ScenarioError) as info:
        with executor.open_executor(stream_task, **kw):
            pass
    assert str(info.value) == message
