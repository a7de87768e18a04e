"""``/events``: the event log, as server-sent events or over a WebSocket.

Each event has a strictly increasing ``seq``; reconnecting with the last one
seen (``?after=SEQ``, or SSE's ``Last-Event-ID``) misses nothing, across
restarts of the service. ``follow=false`` ends the stream at the newest event.
"""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, Header, Query, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import StreamingResponse

from ...core.errors import InputError
from ..deps import Caller, Store
from ..store.follow import follow as follow_log

router = APIRouter(tags=["events"])
MAX_SEQ = 2**62
Seq = Annotated[int, Query(ge=0, le=MAX_SEQ, description="the last seq seen")]


@router.get("/events", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}},
                             "description": "one SSE message per event: id = seq, "
                                            "event = type, data = the event as JSON"}})
async def stream_events(request: Request, store: Store, who: Caller, after: Seq = 0,
                        follow: bool = True,
                        task: Annotated[str | None, Query(
                            max_length=40, description="only this task's events")] = None,
                        last_event_id: Annotated[str | None, Header(
                            max_length=18, description="the last seq seen (SSE reconnection); "
                                                       "a value that is not one is ignored")
                        ] = None):
    if last_event_id is not None and last_event_id.isascii() and last_event_id.isdigit():
        after = max(after, int(last_event_id))
    stopping = request.app.state.stopping

    async def messages():
        async for batch in follow_log(store, after, stopping, until_newest=not follow,
                                      task=task):
            if not batch:
                yield ": keep-alive\n\n"
            for event in batch:
                yield (f"id: {event['seq']}\nevent: {event['type']}\n"
                       f"data: {json.dumps(event, separators=(',', ':'))}\n\n")

    return StreamingResponse(messages(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-store"})


@router.websocket("/events")
async def socket_events(websocket: WebSocket, after: int = 0):
    """The same events as JSON messages; the token comes in the ``Authorization``
    header or as the first message ``{"token": ...}`` (browsers cannot set headers)."""
    store = websocket.app.state.store
    await websocket.accept()
    try:
        token: str | None = (websocket.headers.get("authorization", "")
                             .removeprefix("Bearer ").strip())
        if not token:
            try:
                first = await websocket.receive_json()
            except (KeyError, ValueError):  # a binary frame, or text that is not JSON
                raise InputError('the first message is {"token": "..."}', ("message",),
                                 code="malformed_request") from None
            sent = first.get("token") if isinstance(first, dict) else None
            token = sent if isinstance(sent, str) else None
        await store.run(store.principal, token)
        start = min(max(0, after), MAX_SEQ)  # (SQLite's integers end at 2**63)
        async for batch in follow_log(store, start, websocket.app.state.stopping):
            for event in batch:
                await websocket.send_json(event)
    except InputError as exc:
        await websocket.send_json(exc.to_dict())
        await websocket.close(code=4401 if exc.code == "unauthorized" else 4400)
    except WebSocketDisconnect:
        pass
