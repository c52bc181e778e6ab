"""The viewer's simulations run in a child process (an :class:`armnav.studies.executor.Child`), so that
the server can give up on one.

A run past its wall-clock budget, or one nobody waits for any more, cannot be stopped from
inside (the compiled kernel does not look up from its loop), but its process can be killed:
the server then starts a fresh one and stays up. Validation happens in the child too, so a
hostile scenario (a million links, say) costs the worker, never the server.

A job is a dict: ``{"kind": "simulate", "scenario": {...}, "frames": int | None}``,
``{"kind": "toml", "scenario": {...}}``, ``{"kind": "add_arm", "scenario": {...}}`` or
``{"kind": "load", "toml": "..."}``. The answer is
(HTTP status, JSON text); see :func:`handle`.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
import warnings

from ..support.errors import DomainError, ScenarioError
from ..studies.executor import Child, child_pipes, die_with_parent

READY_TIMEOUT = 300.0   # seconds a new worker may take to start (a first compile takes ~40 s on 2 cores)
POLL = 0.05             # seconds between checks on a run: budget, client gone
ABANDON_AFTER = 0.5     # a run nobody waits for is killed once it has taken this long (the
                        # spare takes over); a shorter one finishes and its answer is dropped
STARTED = "started"     # the worker's word that the compiles are done and the run itself begins


def _error(message: str) -> str:
    from .payload import to_json
    return to_json({"error": message})


def handle(job: dict) -> tuple[int, str]:
    """Do one job in this process: (200, the answer) or (422, ``{"error": ...}``) for input the
    CLI would refuse, with the CLI's one-line message."""
    from ..scenario.loading import from_dict
    from ..support.tomlfile import loads_tables
    from .payload import run_payload, to_json
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            kind = job["kind"]
            if kind == "load":
                sc = from_dict(loads_tables(job["toml"]))   # the file loader's checks (depth, huge integers)
                return 200, to_json({"scenario": sc.to_dict(), "warnings": _messages(caught)})
            if kind == "add_arm":   # the scenario with another arm (armnav.viewer.add_arm)
                from .add_arm import add_arm
                return 200, to_json({"scenario": add_arm(job["scenario"]), "warnings": _messages(caught)})
            sc = from_dict(job["scenario"])
            if kind == "toml":
                return 200, to_json({"toml": sc.to_toml(), "warnings": _messages(caught)})
            from ..run.driver import simulate
            result = simulate(sc)
            return 200, to_json(run_payload(result, frames=job.get("frames"), warnings=_messages(caught)))
        except (ScenarioError, DomainError) as exc:
            return 422, _error(str(exc))


def _messages(caught) -> list[str]:
    return [str(w.message) for w in caught if issubclass(w.category, UserWarning)]


def warm_up_scenarios() -> list:
    """Scenarios whose answers, between them, take every compiled path a response can take: the
    kernel, L_p and its terms over the frames (compose.value_at, values_many), obstacle
    clearances (clearances_many), the speed limit and the landmark attractor."""
    from dataclasses import replace
    from ..scenario.schema import Obstacle
    from ..scenario.examples import paper_example
    sc = paper_example(t_final=1.0)
    return [sc,
            sc.replace(control=replace(sc.control, attractor="landmark", max_joint_speed=0.5)),
            sc.replace(obstacles=(Obstacle(center=(20.0, 5.0), radius=0.5),))]


def _warm_up() -> None:
    """Load (or, the first time, compile) everything a response needs before the first request:
    each warm-up scenario answered as a request is (the answer is dropped)."""
    for sc in warm_up_scenarios():
        data = sc.to_dict()
        handle({"kind": "simulate", "scenario": data, "frames": None})
        _PREPARED.add(_paths(data))


_PREPARED: set = set()   # the compiled paths (see _paths) this process has answered already


def _paths(data) -> tuple | None:
    """What decides which compiled code an answer takes (numba compiles per type, so not the
    sizes): the kinds of obstacle (disks; polygons and walls, whose terms are a kernel of their
    own, MATH.md section 12), the workspace box, an arm's self-collision and joint ranges,
    scalar or per-joint gains, time constants and speed limits, the attractor, the rule, the
    method. None when ``data`` is not tables (prepare then anyway)."""
    try:
        ctl, sim = data.get("control", {}), data.get("simulation", {})
        kinds = sorted({"disk" if "center" in o or "path" in o else next((k for k in ("polygon", "segment") if k in o), "?")
                        for o in data.get("obstacles") or ()})
        arms = data.get("arms") or [data.get("arm") or {}]
        return (bool(data.get("arms")), tuple(kinds), bool(data.get("workspace")), bool(data.get("landmarks")),
                any(bool(a.get("self_collision")) for a in arms), any("angle_limits" in a for a in arms),
                *(type(ctl.get(k)).__name__ for k in ("gain", "tau", "max_joint_speed")),
                *(repr(ctl.get(k)) for k in ("attractor", "switching")), repr(sim.get("method")))
    except (AttributeError, TypeError):
        return None


def _prepare(job: dict) -> None:
    """Compile what this job's answer needs that the warm-up did not (numba compiles once per
    type and caches it on disk), by answering the job's scenario over a moment: the run that
    follows, which the budget bounds, then never compiles, and a run killed at the budget
    loses no compile. Only for a scenario of ordinary size (PREPARE_MAX items per list): a
    huge one's checks and moment would cost what the budget is there to bound, and it takes
    the compiled paths the warm-up took."""
    if job.get("kind") != "simulate" or not _ordinary(job.get("scenario")):
        return
    key = _paths(job["scenario"])
    if key is not None and key in _PREPARED:   # nothing new to compile: no preparation
        return
    from dataclasses import replace
    from ..scenario.loading import from_dict
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = from_dict(job["scenario"])
            sim = replace(sc.simulation, t_final=min(sc.simulation.t_final, 1e-3))
            code, _ = handle({**job, "scenario": sc.replace(simulation=sim).to_dict(), "frames": 2})
        if code == 200 and key is not None:
            _PREPARED.add(key)
    except Exception:  # noqa: BLE001 - the job itself will say what is wrong
        pass


PREPARE_MAX = 64


def _ordinary(data) -> bool:
    if not isinstance(data, dict):
        return False
    lists = [data.get("landmarks"), data.get("obstacles"), data.get("arms")]
    lists += [v for t in data.values() if isinstance(t, dict) for v in t.values()]
    return all(not isinstance(v, list) or len(v) <= PREPARE_MAX for v in lists)


def _main(conn, out) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the server's to handle
    if sys.platform.startswith("linux"):
        die_with_parent()
    try:
        _warm_up()
    except Exception:  # noqa: BLE001 - the jobs will say what is wrong
        pass
    out.send("ready")
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        try:
            _prepare(job)
            out.send(STARTED)   # the server's budget counts from here
            answer = handle(job)
        except (BrokenPipeError, OSError):
            return
        except Exception as exc:  # noqa: BLE001 - a bug; say so and keep serving
            answer = 500, _error(f"internal error: {type(exc).__name__}: {exc}")
        try:
            out.send(answer)
        except (BrokenPipeError, OSError):   # the server has gone
            return


if __name__ == "__main__":
    _main(*child_pipes(sys.argv))


class Worker:
    """One child process doing one job at a time. ``run`` (a coroutine) serialises jobs,
    enforces the budget and gives up on jobs whose client has gone."""

    def __init__(self, budget: float):
        self.budget = float(budget)
        self._ready = False
        self._lock = None
        self._spare = None    # after a restart, a second process waits, so the next one is instant
        self._closing = threading.Event()
        self.restarts = 0
        self._child = self._spawn()

    @property
    def _proc(self):
        return None if self._child is None else self._child.proc

    @staticmethod
    def _spawn() -> Child:
        return Child("armnav.viewer.worker")

    def _wait_ready(self) -> None:
        if self._ready:
            return
        deadline = time.monotonic() + READY_TIMEOUT
        while not self._child.conn.poll(POLL):
            if self._closing.is_set():
                raise RuntimeError("the viewer is stopping")
            if time.monotonic() > deadline:
                raise RuntimeError(f"the simulation worker did not start within {READY_TIMEOUT:g} s")
        if self._child.conn.recv() != "ready":
            raise RuntimeError("the simulation worker sent something unexpected")
        self._ready = True

    def restart(self) -> None:
        """Kill the worker (mid-run, maybe) and carry on with the spare, or a fresh one."""
        self._child.kill()
        self.restarts += 1
        spare, self._spare = self._spare, None
        self._child = spare if spare is not None else self._spawn()
        self._ready = False
        self._spare = self._spawn()

    def closing(self) -> None:
        """The server is stopping: runs in flight end now (503), none start."""
        self._closing.set()

    def stop(self) -> None:
        """Kill the worker and the spare."""
        for child in (self._spare, self._child):
            if child is not None:
                child.kill()
        self._spare, self._child = None, None

    def _exchange(self, job):
        """Send ``job`` (unless None), then the answer if it comes within POLL seconds, else None."""
        if job is not None:
            self._child.send.send(job)
        return self._child.conn.recv() if self._child.conn.poll(POLL) else None

    async def run(self, job: dict, gone=None) -> tuple[int, str]:
        """(HTTP status, JSON text) for ``job``. ``gone`` is an async callable saying whether the
        client has gone (then 499, and the worker is restarted if the run is long)."""
        import anyio
        from anyio import to_thread
        if self._lock is None:
            self._lock = anyio.Lock()
        async with self._lock:
            if gone is not None and await gone():
                return 499, _error("the client went away before the run started")
            if self._closing.is_set():
                return 503, _error("the viewer is stopping")
            try:
                if not self._ready:
                    await to_thread.run_sync(self._wait_ready)
            except (RuntimeError, EOFError, OSError) as exc:
                if self._closing.is_set():
                    return 503, _error(str(exc))
                self.restart()
                return 500, _error(str(exc))
            start = time.monotonic()
            started = False   # until the worker says so it compiles: not the run's budget, and
            try:              # not stopped (a compile killed halfway is lost, and redone next time)
                pending = job
                while True:
                    # one trip to a thread per slice: send (the first time), wait, receive
                    answer = await to_thread.run_sync(self._exchange, pending)
                    pending = None
                    if answer == STARTED:
                        started, start = True, time.monotonic()
                        continue
                    if answer is not None:
                        return answer
                    elapsed = time.monotonic() - start
                    if self._closing.is_set():
                        return 503, _error("the viewer is stopping; the run was stopped")
                    if not started:
                        if elapsed > READY_TIMEOUT:
                            self.restart()
                            return 504, _error(f"compiling the simulation took longer than {READY_TIMEOUT:g} s "
                                               f"and was stopped")
                        continue
                    if elapsed > self.budget:
                        self.restart()
                        what = "placing another arm" if job.get("kind") == "add_arm" else "the run"
                        return 504, _error(f"{what} took longer than the viewer's budget of {self.budget:g} s "
                                           f"of wall clock and was stopped (`armnav view --budget` sets it)")
                    if gone is not None and elapsed > ABANDON_AFTER and await gone():
                        self.restart()
                        return 499, _error("the client went away; the run was stopped")
            except (EOFError, OSError, BrokenPipeError):
                code = self._proc.poll() if self._proc is not None else None
                self.restart()
                return 500, _error(f"the simulation process died (exit code {code}); it was restarted")
