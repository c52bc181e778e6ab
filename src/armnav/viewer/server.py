"""`armnav view`: a local Starlette app (served by uvicorn) for the player page and its API.

    GET  /                 the page
    GET  /api/scenario     the served scenario, as its TOML tables in JSON
    GET  /api/schema       the editable fields (armnav.viewer.form)
    POST /api/simulate     {"scenario": {...}, "frames"?: n} -> the run (armnav.viewer.payload)
    POST /api/toml         {"scenario": {...}} -> {"toml": "..."}
    POST /api/load         {"toml": "..."} -> {"scenario": {...}}
    POST /api/add-arm      {"scenario": {...}} -> {"scenario": {...}}: [[arms]] with one arm more
                           (armnav.viewer.add_arm)

Errors are ``{"error": "..."}``: 400 malformed JSON or body, 413 a body over 1 MB, 415 a body
that does not say it is JSON, 422 an
invalid scenario (the CLI's one-line message, naming the field), 504 a run (or an add-arm search)
past the wall-clock budget (the server stays up). Runs happen in a worker process (armnav.viewer.worker), never
on the event loop.
"""

from __future__ import annotations

import errno
import json
import signal
import socket
import sys
import threading

from ..support import checks
from ..support.errors import ScenarioError

MAX_BODY = 1_000_000      # bytes
DRAIN_LIMIT = 8 * MAX_BODY  # a body up to this is read (and dropped) so the client sees the 413
DEFAULT_BUDGET = 10.0     # seconds of wall clock per run
DEFAULT_PORT = 8765


class _BadRequest(Exception):
    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


LOOPBACK_NAMES = ["127.0.0.1", "localhost", "::1", "[::1]"]


def create_app(scenario=None, *, budget: float = DEFAULT_BUDGET, hosts: list[str] | None = None):
    """The Starlette app serving ``scenario`` (default: the paper's example). ``hosts``: the
    Host headers it answers (default: any); a viewer on 127.0.0.1 answers only its loopback
    names, so a web page elsewhere cannot reach it by DNS rebinding."""
    from contextlib import asynccontextmanager

    from starlette.applications import Starlette
    from starlette.middleware import Middleware
    from starlette.middleware.trustedhost import TrustedHostMiddleware
    from starlette.requests import ClientDisconnect, Request
    from starlette.responses import HTMLResponse, JSONResponse, Response
    from starlette.routing import Route

    from ..scenario.examples import paper_example
    from .form import schema
    from .page import render
    from .payload import MAX_FRAMES
    from .worker import Worker

    _check_scenario(scenario)
    scenario = paper_example() if scenario is None else scenario
    served = scenario.to_dict()
    state: dict = {}
    headers = {"cache-control": "no-store"}

    def error(status: int, message: str):
        return JSONResponse({"error": message}, status_code=status, headers=headers)

    async def body(request: Request) -> dict:
        kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
        if kind != "application/json":
            # also keeps other web pages out: a cross-site JSON POST needs a preflight we refuse
            raise _BadRequest(415, f"the body must be JSON (Content-Type: application/json), got {kind or 'none'!r}")
        length = request.headers.get("content-length")
        if length is not None:
            if not length.isdigit():
                raise _BadRequest(400, f"bad Content-Length {length!r}")
            if int(length) > DRAIN_LIMIT:
                raise _BadRequest(413, f"the body is {int(length)} bytes, over the limit of {MAX_BODY}")
        chunks, size = [], 0
        try:
            async for chunk in request.stream():
                size += len(chunk)
                if size > DRAIN_LIMIT:
                    break
                if size <= MAX_BODY:
                    chunks.append(chunk)
        except ClientDisconnect:   # gone halfway through its body: nobody to answer, nothing to log
            raise _BadRequest(499, "the client went away before its body arrived") from None
        if size > MAX_BODY:
            raise _BadRequest(413, f"the body is over the limit of {MAX_BODY} bytes")
        try:
            data = json.loads(b"".join(chunks))
        except (ValueError, RecursionError) as exc:
            raise _BadRequest(400, f"malformed JSON: {exc}") from None
        if not isinstance(data, dict):
            raise _BadRequest(400, f"the body must be a JSON object, got {type(data).__name__}")
        return data

    def job_from(data: dict, kind: str) -> dict:
        if kind == "load":
            if not isinstance(data.get("toml"), str):
                raise _BadRequest(400, 'the body must be {"toml": "<the scenario file\'s text>"}')
            return {"kind": kind, "toml": data["toml"]}
        if "scenario" not in data:
            raise _BadRequest(400, 'the body must be {"scenario": {...}} (the TOML tables as JSON)')
        from ..support.tomlfile import check_depth
        try:   # as the file loader does; a value nested hundreds deep could not even go to the worker
            check_depth(data["scenario"])
        except ScenarioError as exc:
            raise _BadRequest(422, str(exc)) from None
        job = {"kind": kind, "scenario": data["scenario"]}
        if kind == "simulate" and data.get("frames") is not None:
            n = data["frames"]
            try:
                job["frames"] = checks.integer_between("frames", n, 2, MAX_FRAMES)
            except ScenarioError as exc:
                raise _BadRequest(422, str(exc)) from None
        return job

    def endpoint(kind: str):
        async def handler(request: Request):
            try:
                job = job_from(await body(request), kind)
            except _BadRequest as exc:
                return error(exc.status, str(exc))
            status, text = await state["worker"].run(job, request.is_disconnected)
            return Response(text, status_code=status, media_type="application/json", headers=headers)
        return handler

    async def page(request: Request):
        return HTMLResponse(render("viewer"), headers=headers)

    async def get_scenario(request: Request):
        return JSONResponse(served, headers=headers)

    async def get_schema(request: Request):
        return JSONResponse(schema(), headers=headers)

    @asynccontextmanager
    async def lifespan(app):
        state["worker"] = Worker(budget)
        try:
            yield
        finally:
            state["worker"].stop()

    app = Starlette(routes=[
        Route("/", page),
        Route("/api/scenario", get_scenario),
        Route("/api/schema", get_schema),
        Route("/api/simulate", endpoint("simulate"), methods=["POST"]),
        Route("/api/toml", endpoint("toml"), methods=["POST"]),
        Route("/api/load", endpoint("load"), methods=["POST"]),
        Route("/api/add-arm", endpoint("add_arm"), methods=["POST"]),
    ], lifespan=lifespan, middleware=[Middleware(TrustedHostMiddleware, allowed_hosts=hosts or ["*"])])
    app.state.viewer = state
    return app


def bind(host: str, port: int) -> socket.socket:
    """A listening socket on host:port (port 0: a free one); ScenarioError naming the option."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise ScenarioError(f"`--host` {host!r} does not resolve: {exc.strerror}") from None
    family, _, _, _, address = infos[0]
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(address)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRNOTAVAIL:   # the address, not the port, is what cannot be bound
            raise ScenarioError(f"`--host` {host!r} is not an address of this machine: {exc.strerror} "
                                f"(127.0.0.1 is this machine only; 0.0.0.0 every interface)") from None
        raise ScenarioError(f"`--port` {port} on {host}: {exc.strerror} (`--port 0` picks a free one)") from None
    sock.listen(128)
    sock.set_inheritable(True)
    return sock


def exposure_note(address: str) -> str | None:
    """None for a loopback address (this machine only), else the sentence that says otherwise."""
    import ipaddress
    try:
        if ipaddress.ip_address(address.split("%")[0]).is_loopback:
            return None
    except ValueError:
        pass
    return (f"listening on {address}, not only on this machine (127.0.0.1): anyone who can reach it "
            f"can run simulations here")


def _hosts(sock) -> list[str] | None:
    """The Host headers to answer: the loopback names when bound to loopback (the bound
    address among them, e.g. 127.0.0.2: its own URL), else any."""
    if exposure_note(sock.getsockname()[0]) is not None:
        return None
    own = sock.getsockname()[0]
    return LOOPBACK_NAMES + [h for h in (own, f"[{own}]") if h not in LOOPBACK_NAMES]


def url_of(sock: socket.socket) -> str:
    host, port = sock.getsockname()[:2]
    return f"http://[{host}]:{port}/" if ":" in host else f"http://{host}:{port}/"


STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


def _server(app, sock):
    import contextlib

    import uvicorn

    class Server(uvicorn.Server):
        stopped_by: int | None = None    # the signal that stopped it

        def handle_exit(self, sig, frame):   # Ctrl-C: runs in flight end now, not at their budget
            _closing(app)
            if self.stopped_by is None:
                self.stopped_by = sig
            super().handle_exit(sig, frame)

        @contextlib.contextmanager
        def capture_signals(self):
            """uvicorn's, with SIGHUP (a closed terminal) a graceful stop too, and no signal raised
            again afterwards: :func:`serve` makes the signal its exit code."""
            if threading.current_thread() is not threading.main_thread():
                yield
                return
            original = {sig: signal.signal(sig, self.handle_exit) for sig in STOP_SIGNALS}
            try:
                yield
            finally:
                for sig, handler in original.items():
                    signal.signal(sig, handler)

    config = uvicorn.Config(app, log_level="warning", lifespan="on", access_log=False, timeout_graceful_shutdown=5)
    return Server(config)


def _closing(app) -> None:
    worker = app.state.viewer.get("worker")
    if worker is not None:
        worker.closing()


def serve(scenario=None, *, host: str = "127.0.0.1", port: int = DEFAULT_PORT, sock: socket.socket | None = None,
          open_browser: bool = True, budget: float = DEFAULT_BUDGET, on_start=None) -> int:
    """Serve the viewer until Ctrl-C (on ``sock`` if given, else on host:port). Prints the URL
    as its first line, then, when it listens beyond this machine, says so. Returns 0 when
    stopped by SIGINT (Ctrl-C), 143 by SIGTERM, 129 by SIGHUP, 1 if it could not start."""
    _check_scenario(scenario)
    sock = bind(host, port) if sock is None else sock
    url = url_of(sock)
    print(url, flush=True)
    note = exposure_note(sock.getsockname()[0])
    if note:
        print(f"armnav: warning: {note}", file=sys.stderr, flush=True)
    if on_start is not None:
        on_start()
    server = _server(create_app(scenario, budget=budget, hosts=_hosts(sock)), sock)
    if open_browser:
        import webbrowser
        opener = threading.Timer(0.5, webbrowser.open, args=(url,))
        opener.daemon = True
        opener.start()
    try:
        server.run(sockets=[sock])
    except KeyboardInterrupt:   # uvicorn re-raises the Ctrl-C it caught once it has shut down
        pass
    finally:
        sock.close()
    if not server.started:
        print("armnav: error: the viewer could not start (see above)", file=sys.stderr, flush=True)
        return 1
    sig = server.stopped_by
    if sig is not None and sig != signal.SIGINT:
        print(f"armnav: viewer stopped ({signal.Signals(sig).name})", file=sys.stderr, flush=True)
        return 128 + int(sig)
    print("armnav: viewer stopped", file=sys.stderr, flush=True)
    return 0


def _check_scenario(scenario) -> None:
    from ..scenario.arms import ArmsScenario
    from ..scenario.schema import Scenario
    if scenario is not None and not isinstance(scenario, (Scenario, ArmsScenario)):
        raise TypeError(f"`scenario` must be an armnav.Scenario, an ArmsScenario or None, got {type(scenario).__name__}")


class Running:
    """A viewer served from a background thread (for tests, notebooks, scripts): ``url``, ``stop()``."""

    def __init__(self, scenario=None, *, host: str = "127.0.0.1", port: int = 0, budget: float = DEFAULT_BUDGET,
                 timeout: float = 60.0):
        _check_scenario(scenario)      # before the socket is bound
        self._sock = bind(host, port)
        try:
            self.url = url_of(self._sock)
            self.app = create_app(scenario, budget=budget, hosts=_hosts(self._sock))
            self._server = _server(self.app, self._sock)
        except BaseException:
            self._sock.close()
            raise
        self._thread = threading.Thread(target=self._server.run, kwargs={"sockets": [self._sock]},
                                        name="armnav-view", daemon=True)
        self._thread.start()
        import time
        deadline = time.monotonic() + timeout
        while not self._server.started:
            if not self._thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("the viewer did not start")
            time.sleep(0.01)

    @property
    def worker(self):
        return self.app.state.viewer["worker"]

    def stop(self) -> None:
        _closing(self.app)
        self._server.should_exit = True
        self._thread.join(10)
        self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
