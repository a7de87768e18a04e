"""Following the event log as it grows: what the event streams (``/events``) and the
VDA 5050 transport both read.

The log is read when this process committed something (a counter the store
bumps, glanced at every :data:`GLANCE` seconds) and every :data:`POLL` seconds
for other processes' events; nothing is missed, since each read resumes after
the last ``seq`` seen.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from . import FleetStore

__all__ = ["GLANCE", "KEEPALIVE", "POLL", "RECHECK", "follow"]

#: Seconds between looks at the log while nothing is new (GLANCE: at this process's
#: own commits), and between keep-alives (an empty batch).
POLL, GLANCE, KEEPALIVE = 0.05, 0.005, 15.0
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
    quiet, seen = 0, None  # glances since the last event; what the counter said
    every, keepalive = round(POLL / GLANCE), round(KEEPALIVE / GLANCE)
    checked = time.monotonic()
    while not stopping.is_set():
        if token is not None and time.monotonic() - checked >= RECHECK:
            checked = time.monotonic()
            await store.run(store.principal, token)  # (cheap: tokens re-read at 2 Hz)
        if seen != store.committed or quiet % every == 0:
            seen = store.committed
            batch = await store.run(store.events_after, after, task=task)
            if batch:
                after = batch[-1]["seq"]
                quiet = 0
                yield batch
                continue
            if until_newest:
                return
        await asyncio.sleep(GLANCE)
        quiet += 1
        if quiet % keepalive == 0:
            yield []
