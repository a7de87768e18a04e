"""The FastAPI application: routers, the error contract, body bounds, the sweeper.

Every error is the core's JSON ``{code, loc, message}`` with a 4xx status
(503 when the database does not answer): request validation (422), unknown
paths (404) and methods (405) included. Bodies are bounded before they are
read: :data:`MAX_BODY`, and :data:`~socm.service.routers.model.MAX_UPLOAD` for
``PUT /model`` (our own middleware: FastAPI's ``max_body_size`` answers 413 in
plain text, outside the error contract).

Stopping (SIGTERM or SIGINT to the server) ends the event streams at once:
``app.state.stopping`` is set from the signal, before the server (uvicorn) waits
for the open connections to close, which the streams would otherwise hold for
its whole graceful-shutdown timeout.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
import signal
import threading
import types
import typing
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Protocol

from fastapi import Depends, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse
from fastapi.routing import APIRoute
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException
from starlette.requests import HTTPConnection
from starlette.routing import Match

from .. import __version__
from ..core.errors import InputError
from .errors import from_pydantic
from .routers import caller, events, model, planner, robots, tasks, vda
from .schemas import ErrorOut
from .store import FleetStore
from .streams import StreamLimits, Streams

__all__ = ["MAX_BODY", "create_app"]

log = logging.getLogger("socm.service")


class Transport(Protocol):
    """A way for robots to reach the fleet besides HTTP, run beside the app until
    ``stopping`` is set."""

    async def run(self, stopping: asyncio.Event) -> None: ...
MAX_BODY = 1024 * 1024
DASHBOARD = Path(__file__).parent / "dashboard"
# The page loads nothing but its own assets and talks to nothing but this service.
PAGE_HEADERS = {"Content-Security-Policy": "default-src 'self'; img-src 'self' data:; "
                                           "frame-ancestors 'none'; base-uri 'none'",
                "X-Content-Type-Options": "nosniff", "Referrer-Policy": "no-referrer",
                "Cache-Control": "no-cache"}
APIDOCS = Path(__file__).parent / "apidocs"
# Swagger UI sets style attributes, so styles may be inline; scripts are its own only.
DOCS_HEADERS = {**PAGE_HEADERS, "Content-Security-Policy": (
    "default-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'; "
    "frame-ancestors 'none'; base-uri 'none'; form-action 'none'")}
STATUS = {"not_found": 404, "conflict": 409, "unauthorized": 401, "forbidden": 403,
          "too_large": 413, "unavailable": 503, "method_not_allowed": 405,
          "too_many_requests": 429}


def create_app(store: FleetStore, sweep_every: float | None = None,
               transports: Sequence[Transport] = (), *,
               stream_limits: StreamLimits | None = None,
               close_store: bool = False) -> FastAPI:
    """The service over an opened ``store``; a background thread sweeps every
    ``sweep_every`` seconds (default: a quarter of the heartbeat timeout, at most 1 s);
    ``transports`` (robots that speak another protocol, e.g. VDA 5050 over MQTT) run as
    tasks of the app's lifespan. The event streams are held to ``stream_limits``
    (:mod:`.streams`' defaults when not given). With ``close_store``, the store is closed
    (SQLite's log checkpointed) when the app's lifespan ends."""
    period = sweep_every or min(1.0, store.heartbeat_timeout / 4)

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI):
        # What is loaded by now (the model, numba, the libraries) lives as long as the
        # process: out of the collector's sight, a full collection takes milliseconds,
        # not the quarter second that stalled every request behind it.
        gc.collect()
        gc.freeze()
        app.state.stopping = asyncio.Event()
        done = threading.Event()
        sweeper = threading.Thread(target=_sweep, args=(store, period, done), daemon=True,
                                   name="socm-sweeper")
        sweeper.start()
        running = [asyncio.create_task(t.run(app.state.stopping)) for t in transports]
        try:
            with _stop_on_signals(app.state.stopping):
                yield
        finally:
            app.state.stopping.set()
            done.set()
            for job in running:
                job.cancel()
            await asyncio.gather(*running, return_exceptions=True)
            sweeper.join(timeout=5)
            if close_store:
                store.close()

    app = FastAPI(title="socm fleet service", version=__version__, lifespan=lifespan,
                  # operation ids as the functions are named (submit_task, not
                  # submit_task_tasks_post): what a generated client's methods are called
                  generate_unique_id_function=lambda route: route.name,
                  docs_url=None, redoc_url=None,  # (FastAPI's load scripts from a CDN)
                  dependencies=[Depends(_known_query)],
                  description="Task allocation for a live fleet of heterogeneous robots "
                              "with a Self-Organizing Contextual Map.")
    app.state.store = store
    app.state.stopping = asyncio.Event()
    app.state.streams = Streams(stream_limits)
    app.state.transports = list(transports)
    for router in (robots.router, tasks.router, events.router, model.router, planner.router,
                   vda.router, caller.router):
        app.include_router(router, responses={
            code: {"model": ErrorOut} for code in (401, 403, 404, 409, 413, 422, 503)})

    @app.get("/health", tags=["health"])
    async def health() -> dict[str, str]:
        return {"status": "ok"}

    @app.get("/", include_in_schema=False)
    async def dashboard() -> FileResponse:
        """The dashboard: a page over this API, its assets in the package."""
        return FileResponse(DASHBOARD / "index.html", headers=PAGE_HEADERS)

    app.mount("/dashboard", _Assets(directory=DASHBOARD), name="dashboard")

    @app.get("/docs", include_in_schema=False)
    async def api_docs() -> FileResponse:
        """The API's docs: Swagger UI from the installed ``swagger-ui-py``."""
        return FileResponse(APIDOCS / "index.html", headers=DOCS_HEADERS)

    @app.get("/docs/init.js", include_in_schema=False)
    async def api_docs_script() -> FileResponse:
        return FileResponse(APIDOCS / "init.js", headers=DOCS_HEADERS)

    app.mount("/docs/assets", _Assets(directory=_swagger_ui(), headers=DOCS_HEADERS),
              name="api-docs")

    app.add_exception_handler(InputError, _input_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(HTTPException, _http_error)
    app.add_middleware(_BodyLimit)
    return app


class _Assets(StaticFiles):
    """The page's files, with the page's headers (index.html is reachable here too)."""

    def __init__(self, *, directory: Path, headers: dict[str, str] = PAGE_HEADERS):
        super().__init__(directory=directory)
        self.headers = headers

    def file_response(self, *args, **kwargs):
        response = super().file_response(*args, **kwargs)
        response.headers.update(self.headers)
        return response


def _swagger_ui() -> Path:
    """Swagger UI's files, as ``swagger-ui-py`` installs them."""
    import swagger_ui

    return Path(swagger_ui.__file__).parent / "static"


def _query_names(route: APIRoute) -> dict[str, bool]:
    """The query parameters ``route`` takes, each with whether it takes several values."""
    names = getattr(route, "_socm_query_names", None)
    if names is None:
        names, todo = {}, [route.dependant]
        while todo:  # the endpoint's parameters and its dependencies'
            dependant = todo.pop()
            names.update((p.alias, _takes_many(p.field_info.annotation))
                         for p in dependant.query_params)
            todo.extend(dependant.dependencies)
        vars(route)["_socm_query_names"] = names  # our cache, in the route's namespace
    return names


def _takes_many(annotation) -> bool:
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        return any(_takes_many(a) for a in typing.get_args(annotation))
    return origin in (list, tuple, set, frozenset)


async def _known_query(request: HTTPConnection) -> None:
    """Refuse query parameters an endpoint does not take (a typo would pass unseen), and
    one value given twice where it takes one (which would be kept is a guess)."""
    route = request.scope.get("route")
    # (the API's routes only: the page may be linked with any query string)
    if request.scope.get("query_string") and isinstance(route, APIRoute) \
            and route.include_in_schema:
        names, seen = _query_names(route), set()
        for key, _ in request.query_params.multi_items():
            if key not in names:
                raise InputError("a query parameter this endpoint does not take",
                                 ("query", key), code="unknown_field")
            if key in seen and not names[key]:
                raise InputError("a query parameter given more than once: it takes one "
                                 "value", ("query", key), code="invalid_input")
            seen.add(key)


@contextlib.contextmanager
def _stop_on_signals(stopping: asyncio.Event) -> Iterator[None]:
    """Set ``stopping`` at SIGTERM or SIGINT, then run the handler the server set for it
    (uvicorn's, which starts its shutdown). Only in the main thread, where signals are
    handled, and only over a handler that is Python code (a server's)."""
    if threading.current_thread() is not threading.main_thread():
        yield  # (a test client runs the app in a thread of its own)
        return
    loop = asyncio.get_running_loop()
    chained = {}
    for signum in (signal.SIGTERM, signal.SIGINT):
        handler = signal.getsignal(signum)
        if not callable(handler):
            continue

        def stop(signum, frame, handler=handler) -> None:
            with contextlib.suppress(RuntimeError):  # the loop is closed: nothing to stop
                loop.call_soon_threadsafe(stopping.set)
            handler(signum, frame)

        chained[signum] = (stop, handler)
        signal.signal(signum, stop)
    try:
        yield
    finally:
        for signum, (stop, handler) in chained.items():
            if signal.getsignal(signum) is stop:  # (not replaced since)
                signal.signal(signum, handler)


def _sweep(store: FleetStore, period: float, done: threading.Event) -> None:
    while not done.wait(period):
        try:
            store.sweep()
            store.keep_snapshot()
            store.checkpoint()
        except InputError as exc:  # the database is down: try again next period
            log.warning("sweep skipped: %s", exc)


def error_response(exc: InputError, headers: dict | None = None,
                   status: int | None = None) -> JSONResponse:
    status = status or STATUS.get(exc.code, 422)
    if status == 401:
        headers = {**(headers or {}), "WWW-Authenticate": "Bearer"}
    return JSONResponse(exc.to_dict(), status_code=status, headers=headers)


# The handlers take any Exception, as Starlette calls them; each is registered for one kind.

async def _input_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, InputError)
    return error_response(exc)


async def _validation_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    first = exc.errors()[0]
    # drop pydantic's names of union branches ("list[constrained-str]") from the place
    loc = [p for p in first.get("loc", ()) if isinstance(p, int) or (
        isinstance(p, str) and not ("[" in p or p.startswith("function-")))]
    # a field's bound (a list too long) is bad input, 422; 413 is for the body's bytes
    return error_response(from_pydantic(first, loc), status=422)


async def _http_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, HTTPException)
    if isinstance(exc, _TooLarge):
        return _too_large(exc.limit)
    if exc.status_code == 405:
        # Allow: every method of the path (Starlette names only its first route's)
        allowed = sorted({m for route in request.app.routes
                          if isinstance(route, APIRoute)
                          and route.matches(request.scope)[0] != Match.NONE
                          for m in route.methods or ()})
        return error_response(InputError(f"{request.method} is not allowed on this path",
                                         ("method",), code="method_not_allowed"),
                              {"Allow": ", ".join(allowed)})
    if exc.status_code == 404:
        return error_response(InputError("no such path", ("path",), code="not_found"))
    return error_response(InputError(str(exc.detail), code="malformed_request"))


class _BodyLimit:
    """Refuse a body past its bound with 413 before reading it (by Content-Length), or
    as soon as a streamed body passes it."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        limit = (model.MAX_UPLOAD if scope["path"] == "/model" and scope["method"] == "PUT"
                 else MAX_BODY)
        length = dict(scope["headers"]).get(b"content-length")
        if length is not None and (not length.isdigit() or int(length) > limit):
            return await _too_large(limit)(scope, receive, send)
        seen = 0

        async def counted():
            nonlocal seen
            message = await receive()
            seen += len(message.get("body", b""))
            if seen > limit:  # FastAPI passes an HTTPException from the body through
                raise _TooLarge(limit)
            return message

        await self.app(scope, counted, send)


class _TooLarge(HTTPException):
    """A streamed body past ``limit`` bytes (raised while the body is read)."""

    def __init__(self, limit: int) -> None:
        super().__init__(413)
        self.limit = limit


def _too_large(limit: int) -> JSONResponse:
    return error_response(InputError(f"the request body is larger than {limit:,} bytes",
                                     ("body",), code="too_large"))
