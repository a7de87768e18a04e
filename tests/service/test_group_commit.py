"""Group commit: writes that wait their turn are committed together, in one transaction
of the database-wide lock (PostgreSQL's store runs its calls in one thread, where they
queue up); each caller still gets its own answer or error, and what one refuses
changes nothing of the others'."""

from __future__ import annotations

import asyncio
import threading

import pytest
from service_helpers import check_no_double_dispatch

from socm.fleet import FleetError
from socm.service import FleetStore
from socm.service.store.dialect import MAX_BATCH, OneThread
from socm.service.store.locking import Unavailable


class Writer:
    """A ``run`` reached as a bound method, fresh at each access (as ``store.write_many``
    is): the runner must still see the same one."""

    def __init__(self):
        self.calls: list[list[object]] = []

    def run(self, items: list[object]) -> list[object]:
        self.calls.append(list(items))
        return [ValueError(f"no {i}") if i == "bad" else f"done {i}" for i in items]


def test_writes_queued_behind_a_busy_thread_are_handed_over_together():
    runner, writer, busy = OneThread(), Writer(), threading.Event()

    async def scenario():
        blocker = asyncio.ensure_future(runner(busy.wait, 10))
        await asyncio.sleep(0.05)  # the thread is in the blocker: the rest queue up
        writes = [asyncio.ensure_future(runner.batched(writer.run, i)) for i in (1, "bad")]
        read = asyncio.ensure_future(runner(lambda: "read"))
        writes.append(asyncio.ensure_future(runner.batched(writer.run, 3)))
        await asyncio.sleep(0.05)
        busy.set()
        await blocker
        return await asyncio.gather(*writes, read, return_exceptions=True)

    try:
        one, bad, three, read = asyncio.run(scenario())
    finally:
        runner.close()
    assert writer.calls == [[1, "bad", 3]]  # (the read between did not split them)
    assert (one, three, read) == ("done 1", "done 3", "read")
    assert isinstance(bad, ValueError) and str(bad) == "no bad"  # its caller's alone


def test_a_batch_is_bounded():
    runner, writer, busy = OneThread(), Writer(), threading.Event()

    async def scenario():
        blocker = asyncio.ensure_future(runner(busy.wait, 10))
        await asyncio.sleep(0.05)
        writes = [asyncio.ensure_future(runner.batched(writer.run, i))
                  for i in range(MAX_BATCH + 5)]
        await asyncio.sleep(0.05)
        busy.set()
        await blocker
        return await asyncio.gather(*writes)

    try:
        done = asyncio.run(scenario())
    finally:
        runner.close()
    assert [len(c) for c in writer.calls] == [MAX_BATCH, 5]
    assert done == [f"done {i}" for i in range(MAX_BATCH + 5)]


def _submit(query, request_id=None):
    def command(fleet, now):
        task, events = fleet.submit(query, now, request_id=request_id)
        return task.id, events
    return command


def test_one_command_refused_in_a_batch_leaves_the_others_committed(tmp_path, paper_file):
    store = FleetStore(f"sqlite:///{tmp_path / 'fleet.db'}")
    store.open(paper_file.read_bytes())
    for name in ("Robot #1", "Robot #2", "Robot #3"):
        store.report(name, status="idle")
    first, refused, last = store.write_many([(_submit("Door", "a"), None),
                                             (_submit("no such task"), None),
                                             (_submit("Fire-D", "b"), None)])
    assert (first, last) == ("task-1", "task-2") and refused.code == "unknown_task"
    again = FleetStore(store.url)
    again.open()  # (what was committed, read back)
    assert sorted(again.fleet.tasks) == ["task-1", "task-2"]
    assert again.fleet.by_request == store.fleet.by_request == {"a": "task-1", "b": "task-2"}
    again.close()
    store.close()


def test_a_command_failing_after_it_changed_the_fleet_undoes_the_batch_then_each_alone(
        tmp_path, paper_file):
    store = FleetStore(f"sqlite:///{tmp_path / 'fleet.db'}")
    store.open(paper_file.read_bytes())
    store.report("Robot #2", status="idle")

    def half_done(fleet, now):
        fleet.submit("PU", now)  # (applied in memory, then a failure)
        raise FleetError("failed half-way", ("test",))

    first, failed, last = store.write_many([(_submit("Door"), None), (half_done, None),
                                            (_submit("Fire-D"), None)])
    assert isinstance(failed, FleetError) and str(failed) == "test: failed half-way"
    assert (first, last) == ("task-1", "task-2")  # run again, each on its own
    events = store.events_after(0, limit=10_000)
    assert [e["task"] for e in events if e["type"] == "task_submitted"] == ["task-1",
                                                                            "task-2"]
    assert store.fleet.seq == events[-1]["seq"] and "task-3" not in store.fleet.tasks
    store.close()


@pytest.mark.postgres
def test_concurrent_submissions_on_postgresql_share_transactions_and_book_no_robot_twice(
        postgres, paper_file, monkeypatch):
    pg, _ = postgres
    store = FleetStore(pg.database("group_commit"))
    store.open(paper_file.read_bytes())
    for name in ("Robot #1", "Robot #2", "Robot #3"):
        store.report(name, status="idle")
    transactions = []
    real = store.write_many
    monkeypatch.setattr(store, "write_many",
                        lambda writes: transactions.append(len(writes)) or real(writes))
    queries = ["Door", "PU", "Fire-D", "Door", "no such task"] * 8

    async def scenario():
        return await asyncio.gather(*(store.commit(_submit(q, f"r{i}"))
                                      for i, q in enumerate(queries)),
                                    return_exceptions=True)

    try:
        outcomes = asyncio.run(scenario())
        refused = [o for o in outcomes if isinstance(o, Exception)]
        assert len(refused) == 8 and {e.code for e in refused} == {"unknown_task"}
        assert sum(transactions) == 40 and len(transactions) < 40  # some went together
        events = store.events_after(0, limit=10_000)
        status = check_no_double_dispatch(events)
        assert len(status) == 32 and list(status.values()).count("dispatched") == 3
        other = FleetStore(store.url)
        other.open()
        assert other.fleet.by_request == store.fleet.by_request and \
            len(other.fleet.by_request) == 32
        other.close()
    finally:
        store.close()


def test_a_database_error_in_one_command_fails_the_batch_not_that_caller_alone(
        tmp_path, paper_file):
    """A command's own query that the database fails has failed the transaction the
    batch shares: every caller is told (a 503 each), and nothing is committed."""
    import sqlite3

    import sqlalchemy as sa

    store = FleetStore(f"sqlite:///{tmp_path / 'fleet.db'}")
    store.open(paper_file.read_bytes())
    store.report("Robot #2", status="idle")
    seq = store.fleet.seq

    def lost(fleet, now):
        raise sa.exc.OperationalError("SELECT ...", {}, sqlite3.OperationalError("lost"))

    with pytest.raises(Unavailable, match="retry$"):
        store.write_many([(_submit("Door"), None), (lost, None), (_submit("PU"), None)])
    again = FleetStore(store.url)
    again.open()
    assert again.fleet.seq == seq and again.fleet.tasks == {}
    again.close()
    store.close()
