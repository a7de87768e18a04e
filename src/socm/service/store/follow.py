"""Following the event log as it grows: what the event streams (``/events``) and the
VDA 5050 transport both read.

The log is read when this process commits something (the store tells each
follower at once: :meth:`FleetStore.on_commit`) and every :data:`POLL` seconds
for other processes' events; nothing is missed, since each read resumes after
the last ``seq`` seen.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
import time
from collections.abc import AsyncIterator, Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from . import FleetStore

__all__ = ["KEEPALIVE", "POLL", "RECHECK", "follow"]

#: Seconds between looks at the log while nothing is new (for other processes' events:
#: this process's own commits wake a follower at once), and between keep-alives (an
#: empty batch).
POLL, KEEPALIVE = 0.05, 15.0
#: Seconds between looks at a follower's token (a revoked one ends its stream).
RECHECK = 0.5


async def follow(store: FleetStore, after: int, stopping: asyncio.Event, *,
                 until_newest: bool = False, task: str | None = None,
                 token: str | None = None) -> AsyncIterator[list[dict[str, Any]]]:
    """Batches of events after ``after`` (of one ``task``), as the service sends them:
    forever, or (``until_newest``) until the newest; an empty batch every
    :data:`KEEPALIVE` seconds of quiet. With ``token``, the follower's token is asked
    after again every :data:`RECHECK` seconds: revoked or expired, it raises the
    store's ``unauthorized`` error, and the stream ends."""
    wake = asyncio.Event()
    stop = store.on_commit(_poker(wake))
    checked = spoke = time.monotonic()
    try:
        while not stopping.is_set():
            if token is not None and time.monotonic() - checked >= RECHECK:
                checked = time.monotonic()
                await store.run(store.principal, token)  # (cheap: tokens re-read at 2 Hz)
            wake.clear()  # (before the read: a commit after it wakes the wait below)
            batch = await store.run(store.events_after, after, task=task)
            if batch:
                after = batch[-1]["seq"]
                spoke = time.monotonic()
                yield batch
                continue
            if until_newest:
                return
            if time.monotonic() - spoke >= KEEPALIVE:
                spoke = time.monotonic()
                yield []
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(wake.wait(), POLL)
    finally:
        stop()


def _poker(wake: asyncio.Event) -> Callable[[], None]:
    """What sets ``wake`` when this process commits, from whichever thread commits (on
    the loop's own thread without a wake-up of its selector)."""
    loop, home = asyncio.get_running_loop(), threading.get_ident()

    def poke() -> None:
        if threading.get_ident() == home:
            loop.call_soon(wake.set)
        else:
            loop.call_soon_threadsafe(wake.set)
    return poke
