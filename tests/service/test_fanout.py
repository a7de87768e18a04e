"""One read of the log per commit, fanned out to every follower of the process: many
followers cost one read, a follower resuming from an old ``seq`` gets the history then
the live events with no gap and no repeat, and one that does not read is dropped with
``too_slow`` (naming where to resume) while the others go on."""

from __future__ import annotations

import asyncio
import json

import httpx
import pytest

from socm.client import FleetClient, ServiceError
from socm.core.errors import InputError
from socm.service import FleetStore
from socm.service.store import follow as follow_module
from socm.service.store.follow import Hub


@pytest.fixture
def store(tmp_path, paper_file):
    store = FleetStore(f"sqlite:///{tmp_path / 'fleet.db'}")
    store.open(paper_file.read_bytes(), "paper.npz")
    yield store
    store.close()


def submit(store: FleetStore, n: int = 1) -> None:
    for _ in range(n):
        store.write(lambda fleet, now: (None, fleet.submit({"task": "Door"}, now)[1]))


async def collect(stream, into: list[int], until: int, events: list | None = None) -> None:
    async for batch in stream:
        into.extend(e["seq"] for e in batch)
        if events is not None:
            events.extend(batch)
        if into and into[-1] >= until:
            return


def test_fifty_followers_cost_one_read_per_commit(store, monkeypatch):
    reads = []
    real = store.events_after
    monkeypatch.setattr(store, "events_after",
                        lambda *a, **k: reads.append(a) or real(*a, **k))

    seen: list[dict] = []

    async def run() -> list[list[int]]:
        stopping = asyncio.Event()
        start = store.fleet.seq
        got: list[list[int]] = [[] for _ in range(50)]
        followers = [asyncio.create_task(collect(
            follow_module.follow(store, start, stopping), seqs, start + 3,
            seen if k == 0 else None)) for k, seqs in enumerate(got)]
        await asyncio.sleep(0.1)  # every one joined, and the hub idles
        reads.clear()
        submit(store, 3)  # (each submission: task_submitted, more when dispatched)
        await asyncio.wait_for(asyncio.gather(*followers), 5)
        stopping.set()
        return got

    got = asyncio.run(run())
    assert all(seqs[:3] == got[0][:3] for seqs in got)
    assert got[0][0] == got[0][1] - 1 == got[0][2] - 2
    # this process's own commits are handed over, not read: only the hub's idle polls
    # read the log (a few in the test's tenth of a second), never one per follower
    assert len(reads) <= 4
    # and what they hand over is what the log holds
    assert seen == store.events_after(seen[0]["seq"] - 1, limit=len(seen))


def test_a_follower_from_an_old_seq_gets_history_then_live_with_no_gap(store):
    submit(store, 40)
    first = store.fleet.seq

    async def run() -> list[int]:
        stopping = asyncio.Event()
        seqs: list[int] = []
        # another follower keeps the hub live, ahead of the one resuming
        ahead = asyncio.create_task(collect(follow_module.follow(store, first, stopping),
                                            [], 10**9))
        await asyncio.sleep(0.05)
        submit(store, 5)
        late = asyncio.create_task(collect(follow_module.follow(store, 3, stopping), seqs,
                                           first + 10))
        await asyncio.sleep(0)
        submit(store, 10)
        await asyncio.wait_for(late, 5)
        stopping.set()
        await ahead
        return seqs

    seqs = asyncio.run(run())
    assert seqs == list(range(4, seqs[-1] + 1))


def test_a_follower_that_does_not_read_is_dropped_and_the_others_go_on(store):
    async def run() -> tuple[InputError, list[int], int]:
        stopping = asyncio.Event()
        hub = Hub(store, buffer=20)
        start = store.fleet.seq
        slow = hub.follow(start, stopping)
        fast: list[int] = []
        first = asyncio.create_task(anext(slow))  # (a follower joins when first asked)
        reader = asyncio.create_task(collect(hub.follow(start, stopping), fast, 10**9))
        await asyncio.sleep(0.05)
        submit(store)
        seen = (await asyncio.wait_for(first, 5))[-1]["seq"]
        for _ in range(30):  # the slow one reads nothing while more than 20 events pass
            submit(store)
            await asyncio.sleep(0.005)
        await asyncio.sleep(0.2)
        try:
            await anext(slow)
        except InputError as exc:
            error = exc
        stopping.set()
        await reader
        return error, fast, seen

    error, fast, seen = asyncio.run(run())
    assert error.code == "too_slow" and error.loc == ("after",)
    assert f"reconnect with after={seen}" in str(error)
    assert fast == list(range(fast[0], fast[-1] + 1)) and len(fast) >= 31


def test_the_client_reconnects_after_too_slow_from_the_last_event_it_saw():
    asked: list[str] = []
    event = {"seq": 0, "type": "task_canceled", "unix_millis_time": 0, "robot": None,
             "task": "task-1", "reason": "", "data": {}}

    def answer(request: httpx.Request) -> httpx.Response:
        after = int(request.url.params["after"])
        asked.append(request.url.params["after"])
        lines = [f"id: {s}\nevent: task_canceled\ndata: "
                 f"{json.dumps({**event, 'seq': s})}\n\n"
                 for s in range(after + 1, after + 3)]
        if after == 0:  # the first stream ends: too slow
            lines.append('event: error\ndata: {"code": "too_slow", "loc": ["after"], '
                         '"message": "reconnect with after=2"}\n\n')
        return httpx.Response(200, headers={"content-type": "text/event-stream"},
                              text="".join(lines))

    client = FleetClient("http://fleet", token="t", transport=httpx.MockTransport(answer))
    got = []
    for e in client.events(0, follow=True):
        got.append(e["seq"])
        if len(got) == 4:
            break
    assert got == [1, 2, 3, 4] and asked == ["0", "2"]
    with pytest.raises(ServiceError) as info:  # not following: the error is the caller's
        list(client.events(0))
    assert info.value.code == "too_slow"


def test_a_client_of_several_urls_moves_on_when_one_cannot_be_reached():
    """A call that never reached a service goes to the next at once; a submission that
    got no answer is sent to the next with the same request id; a call that is not safe
    to repeat and may have reached one is not sent again."""
    seen: list[tuple[str, str, str]] = []
    down = {"a"}

    def answer(request: httpx.Request) -> httpx.Response:
        host = request.url.host
        seen.append((host, request.method, request.url.path))
        if host in down:
            raise httpx.ConnectError("refused", request=request)
        if host == "c":
            raise httpx.ReadTimeout("no answer", request=request)
        if request.url.path == "/robots":
            return httpx.Response(200, json=[])
        body = json.loads(request.content)
        return httpx.Response(201, json={"error": "unused", **body})

    client = FleetClient(urls=["http://a", "http://b"], token="t",
                         transport=httpx.MockTransport(answer))
    assert client.list_robots() == [] and client.url == "http://b"
    assert seen == [("a", "GET", "/robots"), ("b", "GET", "/robots")]
    with pytest.raises(ValueError):
        FleetClient("http://a", urls=["http://b"])
    # a start that may have reached a service and got no answer is not sent again
    cut = FleetClient(urls=["http://c", "http://b"], token="t",
                      transport=httpx.MockTransport(answer))
    seen.clear()
    with pytest.raises(ServiceError) as info:
        cut.start_task("task-1")
    assert info.value.code == "unreachable" and seen == [("c", "POST", "/tasks/task-1/start")]
    # every service down: one error naming them all
    down.add("b")
    with pytest.raises(ServiceError) as info:
        client.list_robots()
    assert "http://a nor http://b" in str(info.value)


class LogOnly:
    """A store as the hub sees one: a log, commits told to it (``mine``) or not (another
    process's), and reads that may take a turn of the loop (PostgreSQL's thread)."""

    def __init__(self) -> None:
        self.log: list[dict] = []
        self.tells: dict[int, object] = {}
        self.before_read = None  # called as a read starts (a commit meanwhile)

    def committed_seq(self) -> int:
        return len(self.log)

    def on_commit(self, tell):
        self.tells[id(tell)] = tell
        return lambda: self.tells.pop(id(tell), None)

    async def run(self, method, *args, **kwargs):
        if method == self.events_after and self.before_read is not None:
            then, self.before_read = self.before_read, None
            then()
        out = method(*args, **kwargs)
        await asyncio.sleep(0)
        return out

    def events_after(self, seq, limit=500, task=None):
        return [e for e in self.log if e["seq"] > seq][:limit]

    def commit(self, mine: bool = True, later=None) -> None:
        event = {"seq": len(self.log) + 1, "type": "task_canceled", "task": None}
        self.log.append(event)
        for tell in list(self.tells.values()) if mine else ():
            (later or (lambda f, e: f(e)))(tell, [event])


@pytest.mark.parametrize("followers", [1, 40])
def test_another_process_s_commit_between_two_of_ours_reaches_every_follower(followers):
    async def run() -> list[list[int]]:
        store, stopping = LogOnly(), asyncio.Event()
        hub = Hub(store)
        got: list[list[int]] = [[] for _ in range(followers)]
        jobs = [asyncio.create_task(collect(hub.follow(0, stopping), seqs, 3))
                for seqs in got]
        await asyncio.sleep(0.05)
        store.commit()  # ours, another process's, ours: before the hub's next turn
        store.commit(mine=False)
        store.commit()
        await asyncio.wait_for(asyncio.gather(*jobs), 5)
        stopping.set()
        return got

    assert all(seqs == [1, 2, 3] for seqs in asyncio.run(run()))


def test_a_commit_handed_over_during_a_read_is_not_handed_twice():
    async def run() -> list[int]:
        loop = asyncio.get_running_loop()
        store, stopping = LogOnly(), asyncio.Event()
        hub, got = Hub(store), []

        async def busy() -> None:  # a follower slow with what it gets (VDA on_event)
            async for batch in hub.follow(0, stopping):
                got.extend(e["seq"] for e in batch)
                await asyncio.sleep(0.01)
        job = asyncio.create_task(busy())
        await asyncio.sleep(0.05)
        # a write commits while the hub's poll is reading the log
        store.before_read = lambda: store.commit(later=loop.call_soon)
        await asyncio.sleep(0.3)
        stopping.set()
        await job
        return got

    assert asyncio.run(run()) == [1]


def test_sqlite_s_change_counter_sees_another_process_s_commit(tmp_path, paper_file):
    """A read asks the log's last seq on a connection kept open (no pooled checkout):
    it must still see what another store (another process) committed since."""
    url = f"sqlite:///{tmp_path / 'fleet.db'}"
    one, two = FleetStore(url), FleetStore(url)
    try:
        one.open(paper_file.read_bytes())
        two.open()
        seq = one.fleet.seq
        assert one.dialect.notified_newer(seq) is False
        two.write(lambda fleet, now: (None, fleet.submit("Door", now)[1]))
        assert one.dialect.notified_newer(seq) is True
        assert one.read(lambda fleet, now: fleet.seq) == two.fleet.seq > seq
        assert one.dialect.notified_newer(one.fleet.seq) is False
    finally:
        one.close()
        two.close()
