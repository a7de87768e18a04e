"""``/events``: the event log, as server-sent events or over a WebSocket.

Each event has a strictly increasing ``seq``; reconnecting with the last one
seen (``?after=SEQ``, or SSE's ``Last-Event-ID``) misses nothing, across
restarts of the service. ``follow=false`` ends the stream at the newest event.
A client that does not ask for an event stream (``Accept: text/event-stream``,
as EventSource does) gets a JSON page of events instead, ``limit`` at a time
after ``after``, and the answer ends: a plain ``curl`` does not hang.

The streams are bounded (:mod:`socm.service.streams`): a WebSocket presents its
token within a few seconds, and past the number of open streams a token, or the
process, may hold, a new one is refused (429, or the WebSocket close code 4429).
When the service stops, every stream ends at once (a WebSocket is closed with
1001, *going away*): a client reconnects with the last ``seq`` it saw. So does a
client that reads too slowly: past :data:`~socm.service.store.follow.BUFFER` events
waiting for it, its stream ends with ``too_slow`` (close code 4410).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import Awaitable, Callable
from typing import Annotated, Any

import anyio
from fastapi import APIRouter, Header, Query, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import StreamingResponse
from fastapi.security.utils import get_authorization_scheme_param
from starlette.types import Receive, Scope, Send

from ...core.errors import InputError
from ...core.names import clean_name
from ..deps import Caller, Store, respond
from ..schemas import ErrorOut, EventOut
from ..store import FleetStore
from ..store.follow import GATHER
from ..store.follow import follow as follow_log
from ..streams import Streams

router = APIRouter(tags=["events"])
MAX_SEQ = 2**62
Seq = Annotated[int, Query(ge=0, le=MAX_SEQ, description="the last seq seen")]
#: The close code of a WebSocket refused with each error code (4400 for the others);
#: one that presents no token in time is closed with :data:`TIMED_OUT`.
CLOSE_CODES = {"unauthorized": 4401, "forbidden": 4403, "too_slow": 4410,
               "too_many_requests": 4429}
TIMED_OUT, GOING_AWAY = 4408, 1001


#: Events a JSON page holds, at most (``limit``).
MAX_PAGE = 1000


@router.get("/events", response_model=list[EventOut],
            responses={200: {"content": {"text/event-stream": {}},
                             "description": "with ``Accept: text/event-stream``: one SSE "
                                            "message per event (id = seq, event = type, "
                                            "data = the event as JSON), followed unless "
                                            "``follow=false``; else a JSON page of events "
                                            "(``limit`` after ``after``)"},
                       429: {"model": ErrorOut,
                             "description": "too many event streams open: this token's, "
                                            "or this service process's"}})
async def read_events(request: Request, store: Store, who: Caller, after: Seq = 0,
                        follow: bool = True,
                        task: Annotated[str | None, Query(
                            max_length=40, description="only this task's events")] = None,
                        last_event_id: Annotated[str | None, Header(
                            max_length=18, description="the last seq seen (SSE reconnection); "
                                                       "a value that is not one is ignored")
                        ] = None,
                        limit: Annotated[int, Query(
                            ge=1, le=MAX_PAGE, description="a JSON page's events, at most")
                        ] = 100):
    """The event log after ``after``: as server-sent events for a client that asks for
    them (``Accept: text/event-stream``), else as a JSON page."""
    if last_event_id is not None and last_event_id.isascii() and last_event_id.isdigit():
        after = max(after, int(last_event_id))
    if task is not None:  # (the name rule, as for a task id in a path)
        task = clean_name(task, "a task id", ("query", "task"))
    if "text/event-stream" not in request.headers.get("accept", ""):
        page = await store.run(store.events_after, after, limit, task)
        return respond(page, seq=page[-1]["seq"] if page else after)
    stopping = request.app.state.stopping

    # (the caller's token is known by now: a missing or unknown one answered 401)
    _, token = get_authorization_scheme_param(request.headers.get("authorization"))

    async def messages():
        try:
            async for batch in follow_log(store, after, stopping, until_newest=not follow,
                                          task=task, token=token, gather=GATHER):
                if not batch:
                    yield ": keep-alive\n\n"
                else:  # (one write per batch, however many events it holds)
                    yield batch.sse
        except InputError as exc:  # the token revoked or expired, or too slow: the end
            yield f"event: error\ndata: {json.dumps(exc.to_dict())}\n\n"
    streams: Streams = request.app.state.streams
    return _Counted(streams.take(token), messages(), media_type="text/event-stream",
                    headers={"Cache-Control": "no-store"})


class _Counted(StreamingResponse):
    """A stream that ends its count when it ends, however it ends (at the newest event,
    the client gone, the service stopping, an error)."""

    def __init__(self, end: Callable[[], None], *args: Any, **kwargs: Any) -> None:
        self._end = end
        try:
            super().__init__(*args, **kwargs)
        except BaseException:
            end()
            raise

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        try:
            await super().__call__(scope, receive, send)
        finally:
            self._end()


@router.websocket("/events")
async def socket_events(websocket: WebSocket, after: int = 0):
    """The same events as JSON messages; the token comes in the ``Authorization``
    header or as the first message ``{"token": ...}`` (browsers cannot set headers),
    within :data:`~socm.service.streams.AUTH_TIMEOUT` seconds."""
    store: FleetStore = websocket.app.state.store
    streams: Streams = websocket.app.state.streams
    stopping: asyncio.Event = websocket.app.state.stopping
    await websocket.accept()
    try:
        token = (websocket.headers.get("authorization", "").removeprefix("Bearer ").strip())
        if not token:
            with streams.awaiting_token():
                token = await _token_message(websocket, streams.limits.auth_timeout, stopping)
        await store.run(store.principal, token)
        with streams.stream(token):
            start = min(max(0, after), MAX_SEQ)  # (SQLite's integers end at 2**63)
            if await _send_events(websocket, store, start, stopping, token):
                await _close(websocket, GOING_AWAY)
    except _TooLate:
        timeout = streams.limits.auth_timeout
        await _close(websocket, TIMED_OUT, InputError(
            f"no token within {timeout:g} s of opening: send {{\"token\": \"...\"}} first, "
            "or use the Authorization header", ("token",), code="unauthorized"))
    except InputError as exc:
        await _close(websocket, CLOSE_CODES.get(exc.code, 4400), exc)
    except _Stopping:
        await _close(websocket, GOING_AWAY)
    except WebSocketDisconnect:
        pass


class _Stopping(Exception):
    """The service stopped while a socket waited for its token."""


class _TooLate(Exception):
    """No token came in time."""


async def _token_message(websocket: WebSocket, timeout: float,
                         stopping: asyncio.Event) -> str:
    """The token of the first message ("" if it holds none); :class:`_TooLate` when none
    came in time."""
    try:
        with anyio.fail_after(timeout):
            which, first = await _first(websocket.receive_json, stopping.wait)
    except TimeoutError:
        raise _TooLate from None
    except (KeyError, ValueError):  # a binary frame, or text that is not JSON
        raise InputError('the first message is {"token": "..."}', ("message",),
                         code="malformed_request") from None
    if which == 1:
        raise _Stopping
    sent = first.get("token") if isinstance(first, dict) else None
    return sent if isinstance(sent, str) else ""


async def _send_events(websocket: WebSocket, store: FleetStore, start: int,
                       stopping: asyncio.Event, token: str) -> bool:
    """Send the events after ``start`` until the client leaves (``False``) or the
    service stops (``True``). What the client sends meanwhile is read and dropped: so a
    client that leaves is seen at once, not at the next event."""
    async def send() -> None:
        async for batch in follow_log(store, start, stopping, token=token, gather=GATHER):
            for text in batch.encoded:
                await websocket.send_text(text)

    async def until_closed() -> None:
        while (await websocket.receive())["type"] != "websocket.disconnect":
            pass

    which, _ = await _first(send, until_closed, stopping.wait)
    return which != 1


async def _first(*steps: Callable[[], Awaitable[Any]]) -> tuple[int, Any]:
    """Run ``steps`` at once until one ends, and stop the others: which one it was and
    what it returned (what it raised is raised here, as it is)."""
    ended: list[tuple[int, Any, Exception | None]] = []
    async with anyio.create_task_group() as group:
        async def run(which: int, step: Callable[[], Awaitable[Any]]) -> None:
            try:
                ended.append((which, await step(), None))
            except Exception as exc:  # (raised again below, outside the group)
                ended.append((which, None, exc))
            group.cancel_scope.cancel()

        for which, step in enumerate(steps):
            group.start_soon(run, which, step)
    which, value, error = ended[0]
    if error is not None:
        raise error
    return which, value


async def _close(websocket: WebSocket, code: int, error: InputError | None = None) -> None:
    """Send ``error`` and close with ``code``; nothing if the client is gone already."""
    with contextlib.suppress(WebSocketDisconnect, RuntimeError, OSError):
        if error is not None:
            await websocket.send_json(error.to_dict())
        await websocket.close(code=code)
