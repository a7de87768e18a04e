"""Following the event log as it grows: what the event streams (``/events``) and the
VDA 5050 transport both read.

One :class:`Hub` per process (and event loop) reads each new stretch of the log
once and hands it to every follower in memory: a commit costs one read however
many follow, and this process's own commits none (the store hands them over as
it commits: :meth:`FleetStore.on_commit`). It reads every :data:`POLL` seconds
for other processes' events, and whenever they came between this process's. A
follower that resumes from an older ``seq`` reads that history from the log
itself, then joins. Each follower's backlog is bounded
(:data:`BUFFER` events): one that falls further behind (a client that does not
read) is dropped with ``too_slow``, naming the ``seq`` to resume after, and holds
nothing more.
"""

from __future__ import annotations

import asyncio
import collections
import functools
import json
import logging
import math
import threading
import time
import weakref
from collections.abc import AsyncIterator, Callable, Iterable
from typing import TYPE_CHECKING, Any

from ...core.errors import InputError

if TYPE_CHECKING:
    from . import FleetStore

__all__ = ["BUFFER", "GATHER", "KEEPALIVE", "POLL", "RECHECK", "SENDS", "Batch", "Hub",
           "follow"]

#: Seconds between looks at the log while nothing is new (for other processes' events:
#: this process's own commits wake the hub at once), and between keep-alives (an
#: empty batch).
POLL, KEEPALIVE = 0.05, 15.0
#: Seconds between looks at a follower's token (a revoked one ends its stream).
RECHECK = 0.5
#: Events a follower may have waiting, unsent, before it is dropped as too slow.
BUFFER = 10_000
#: Events read from the log at a time.
READ = 500
#: Sends a second, of all event streams of a process together, past which each stream
#: gathers what comes before its next send (for at most :data:`GATHER` seconds): a
#: busy fleet's hundreds of commits a second reach 300 clients as about 13 writes
#: a second each, and one client as each commit (the first after a quiet spell goes
#: at once).
SENDS, GATHER = 4000, 0.1
#: Followers woken at a time: between slices the loop answers requests, so a commit
#: seen by hundreds of streams does not hold a request back for all their sends.
SLICE = 32

log = logging.getLogger("socm.service")


class Batch(list[dict[str, Any]]):
    """Events in ``seq`` order, each encoded once however many streams send it: a batch
    joined from others (:meth:`joined`) reuses their encodings."""

    _parts: tuple[Batch, ...] = ()

    @classmethod
    def joined(cls, parts: Iterable[Batch]) -> Batch:
        parts = tuple(parts)
        out = cls(e for part in parts for e in part)
        out._parts = parts
        return out

    @functools.cached_property
    def encoded(self) -> list[str]:
        if self._parts:
            return [text for part in self._parts for text in part.encoded]
        return [json.dumps(event, separators=(",", ":")) for event in self]

    @functools.cached_property
    def sse(self) -> str:
        """The batch as server-sent events: id = seq, event = type, data = the event."""
        if self._parts:
            return "".join(part.sse for part in self._parts)
        return "".join(f"id: {e['seq']}\nevent: {e['type']}\ndata: {text}\n\n"
                       for e, text in zip(self, self.encoded, strict=True))


class _Signal:
    """An event a task waits on with a timeout, without a task per wait (as
    ``asyncio.wait_for`` makes): hundreds of followers wait hundreds of times a second."""

    def __init__(self) -> None:
        self._set = False
        self._waiter: asyncio.Future[None] | None = None

    def set(self) -> None:
        self._set = True
        if self._waiter is not None and not self._waiter.done():
            self._waiter.set_result(None)

    def clear(self) -> None:
        self._set = False

    async def wait(self, timeout: float) -> None:
        """Until set, or ``timeout`` seconds."""
        if self._set:
            return
        loop = asyncio.get_running_loop()
        waiter = self._waiter = loop.create_future()
        timer = loop.call_later(timeout, _settle, waiter)
        try:
            await waiter
        finally:
            timer.cancel()
            self._waiter = None


def _settle(waiter: asyncio.Future[None]) -> None:
    if not waiter.done():
        waiter.set_result(None)


class _Follower:
    def __init__(self, task: str | None, after: int):
        self.task = task
        self.after = after  # the last seq handed out
        self.waiting: collections.deque[Batch] = collections.deque()
        self.backlog = 0  # events waiting
        self.behind = False
        self.ready = _Signal()

    def take(self, batch: Batch, bound: int) -> None:
        if self.behind:
            return
        if self.task is not None:
            batch = Batch(e for e in batch if e["task"] == self.task)
            if not batch:
                return
        self.backlog += len(batch)
        if self.backlog > bound and self.backlog > len(batch):  # dropped: let go of all
            # (one batch alone is taken, however large: only a backlog is too slow)
            self.behind, self.backlog = True, 0
            self.waiting.clear()
        else:
            self.waiting.append(batch)
        self.ready.set()


class Hub:
    """The log read once per change, for every follower of one process."""

    def __init__(self, store: FleetStore, buffer: int = BUFFER):
        self.store = store
        self.buffer = buffer
        self.seq = 0  # the last seq read
        self._followers: set[_Follower] = set()
        self._wake = _Signal()
        self._reader: asyncio.Task[None] | None = None
        self._mine: list[dict[str, Any]] = []  # this process's commits, not yet handed out

    async def follow(self, after: int, stopping: asyncio.Event, *, task: str | None = None,
                     token: str | None = None, gather: float = 0.0
                     ) -> AsyncIterator[Batch]:
        """Batches of events after ``after`` (of one ``task``), forever; an empty batch
        every :data:`KEEPALIVE` seconds of quiet. With ``token``, the token is asked
        after every :data:`RECHECK` seconds (revoked or expired: its ``unauthorized``
        error ends the stream). Too far behind: ``too_slow``. A batch comes at least
        ``gather`` seconds after the one before (what came meanwhile, together), or
        less while few follow (:data:`SENDS`)."""
        store = self.store
        me = _Follower(task, after)
        self._join(me, stopping)
        checked = spoke = time.monotonic()
        sent = -math.inf
        try:
            while me.after < self.seq:  # the history before joining, from the log
                batch = await store.run(store.events_after, me.after, READ, task)
                batch = [e for e in batch if e["seq"] <= self.seq]
                if not batch:
                    break
                me.after = batch[-1]["seq"]
                spoke = time.monotonic()
                yield Batch(batch)
            while not stopping.is_set():
                if token is not None and time.monotonic() - checked >= RECHECK:
                    checked = time.monotonic()
                    await store.run(store.principal, token)  # (cheap: re-read at 2 Hz)
                if me.behind:
                    raise InputError(f"the stream fell more than {self.buffer} events "
                                     f"behind: reconnect with after={me.after}",
                                     ("after",), code="too_slow")
                pause = min(gather, len(self._followers) / SENDS)
                if me.waiting and pause and time.monotonic() - sent < pause:
                    await asyncio.sleep(pause - (time.monotonic() - sent))
                    continue
                if me.waiting:  # all that waits, as one batch: one send, however many
                    batch = me.waiting.popleft() if len(me.waiting) == 1 else \
                        Batch.joined(me.waiting)
                    me.waiting.clear()
                    me.backlog = 0
                    batch = _rising(batch, me.after)  # (less what it read with the history)
                    if batch:
                        me.after = batch[-1]["seq"]
                        spoke = sent = time.monotonic()
                        yield batch
                    continue
                if time.monotonic() - spoke >= KEEPALIVE:
                    spoke = time.monotonic()
                    yield Batch()
                me.ready.clear()
                self._keep_reading(stopping)  # (one that failed is started again)
                await me.ready.wait(RECHECK if token is not None else KEEPALIVE)
        finally:
            self._followers.discard(me)

    def _join(self, me: _Follower, stopping: asyncio.Event) -> None:
        if self._reader is None:
            self.seq = self.store.committed_seq()
        elif self._reader.done() and not self._followers:  # (nobody followed meanwhile)
            self.seq = max(self.seq, self.store.committed_seq())
        self._followers.add(me)
        self._keep_reading(stopping)

    def _poker(self) -> Callable[[list[dict[str, Any]]], None]:
        """What hands this process's commits to the reader, from whichever thread
        commits (on the loop's own thread without a wake-up of its selector)."""
        loop, home = asyncio.get_running_loop(), threading.get_ident()

        def committed(events: list[dict[str, Any]]) -> None:
            last = self._mine[-1]["seq"] if self._mine else self.seq
            fresh = [e for e in events if e["seq"] > last]
            if not fresh:
                return
            if fresh[0]["seq"] != last + 1:  # another process's commits came between
                self._mine = []  # (the reader reads them all from the log)
                self._wake.set()
                return
            if not self._mine and len(self._followers) <= SLICE:  # (few: at once)
                batch = Batch(fresh)
                self.seq = fresh[-1]["seq"]
                for follower in list(self._followers):
                    follower.take(batch, self.buffer)
                return
            self._mine.extend(fresh)  # (the reader hands them over, a slice at a time)
            self._wake.set()

        def poke(events: list[dict[str, Any]]) -> None:
            if threading.get_ident() == home:
                committed(events)  # (in the commit: a follower waits no loop turn for it)
            else:
                loop.call_soon_threadsafe(committed, events)
        return poke

    def _keep_reading(self, stopping: asyncio.Event) -> None:
        if (self._reader is None or self._reader.done()) and not stopping.is_set():
            self._reader = asyncio.create_task(self._read(stopping))

    async def _read(self, stopping: asyncio.Event) -> None:
        """Read what is new while anyone follows; hand it to each."""
        store, wake = self.store, self._wake
        stop = store.on_commit(self._poker())
        try:
            while self._followers and not stopping.is_set():
                wake.clear()  # (before the read: a commit after it wakes the wait below)
                mine, self._mine = self._mine, []
                if mine and mine[0]["seq"] == self.seq + 1:  # this process's: no read
                    batch = Batch(mine)  # (contiguous: committed() keeps it so)
                else:  # (others' commits came between, or none of ours: the log says)
                    try:
                        read = await store.run(store.events_after, self.seq, READ)
                    except Exception as exc:  # (the database away: the followers wait)
                        log.warning("reading the event log: %s", exc)
                        read = []
                    # (what committed() handed over during the read is not handed twice)
                    batch = Batch(e for e in read if e["seq"] > self.seq)
                if batch:
                    self.seq = max(self.seq, batch[-1]["seq"])
                    for i, follower in enumerate(list(self._followers), 1):
                        follower.take(batch, self.buffer)
                        if i % SLICE == 0:  # (requests are answered between slices)
                            await asyncio.sleep(0)
                    continue
                await wake.wait(POLL)
        finally:
            stop()
            _wake_all(self._followers)


def _rising(batch: Batch, seq: int) -> Batch:
    """The events of ``batch`` after ``seq``, each after the one kept before it:
    ``batch`` itself when that is all of it (the common case, its encodings shared
    with the other streams), else a new batch."""
    out: Batch | None = None
    last = seq
    for i, event in enumerate(batch):
        if event["seq"] > last:
            last = event["seq"]
            if out is not None:
                out.append(event)
        elif out is None:  # (the first to drop: a batch of those kept before it)
            out = Batch(batch[:i])
    return batch if out is None else out


def _wake_all(followers: Iterable[_Follower]) -> None:
    for follower in followers:
        follower.ready.set()


#: Each store's hub, per event loop (a test may run several apps, each on its own loop).
_HUBS: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, dict[int, Hub]] = \
    weakref.WeakKeyDictionary()


def hub_of(store: FleetStore) -> Hub:
    """``store``'s hub on the running event loop."""
    hubs = _HUBS.setdefault(asyncio.get_running_loop(), {})
    hub = hubs.get(id(store))
    if hub is None or hub.store is not store:
        hub = hubs[id(store)] = Hub(store)
    return hub


async def follow(store: FleetStore, after: int, stopping: asyncio.Event, *,
                 until_newest: bool = False, task: str | None = None,
                 token: str | None = None, gather: float = 0.0) -> AsyncIterator[Batch]:
    """Batches of events after ``after`` (of one ``task``), as the service sends them:
    forever (through the store's :class:`Hub`; ``gather``: :meth:`Hub.follow`'s), or
    (``until_newest``) until the newest, read from the log."""
    if not until_newest:
        async for batch in hub_of(store).follow(after, stopping, task=task, token=token,
                                                gather=gather):
            yield batch
        return
    while not stopping.is_set():
        batch = Batch(await store.run(store.events_after, after, READ, task))
        if not batch:
            return
        after = batch[-1]["seq"]
        yield batch


