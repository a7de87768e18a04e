"""On PostgreSQL every commit to the log is notified (a trigger, ``LISTEN socm_events``):
a process reads what others committed when told of it, and a read or a heartbeat asks
the database nothing when nothing was committed; writes still read under the lock."""

from __future__ import annotations

import pytest
from service_helpers import until

from socm.service import FleetStore

pytestmark = pytest.mark.postgres


def submit(store: FleetStore) -> str:
    return store.write(lambda fleet, now: (lambda t: (t[0].id, t[1]))(
        fleet.submit("Door", now)))


@pytest.fixture
def two(request, postgres, paper_file):
    """Two stores (two processes' worth) on one new database."""
    pg, _ = postgres
    url = pg.database(request.node.name.removeprefix("test_")[:60])
    one, other = FleetStore(url), FleetStore(url)
    one.open(paper_file.read_bytes(), "paper.npz")
    other.open()
    yield one, other
    one.close()
    other.close()


def test_a_commit_of_one_process_is_notified_to_the_other(two, monkeypatch):
    one, other = two
    assert other.read(lambda fleet, now: fleet.seq) == one.fleet.seq
    until("the other process listening", lambda: other.dialect._listener is not None
          and other.dialect._listener.live, 10)
    # nothing committed: reads and heartbeats ask the database nothing
    asked = []
    real = other.read_engine.connect
    monkeypatch.setattr(other.read_engine, "connect",
                        lambda *a, **k: asked.append(1) or real(*a, **k))
    for _ in range(20):
        other.read(lambda fleet, now: len(fleet.tasks))
        other.report("Robot #1")
    assert asked == []
    task = submit(one)  # committed by the other process: notified, then read
    until("the commit notified", lambda: other.dialect.notified_newer(other.fleet.seq),
          5)
    assert other.read(lambda fleet, now: fleet.tasks[task].status) == "queued"
    assert asked == [1] and other.fleet.seq == one.fleet.seq


def test_a_write_reads_under_the_lock_whatever_it_was_told(two):
    """The notification may come after the commit: a write never trusts it (it would
    decide on a fleet that misses another process's last commit)."""
    one, other = two
    for name in ("Robot #1", "Robot #2", "Robot #3"):
        one.report(name, status="idle")
    other.dialect.notified_newer = lambda seq: False  # (told nothing, ever)
    first = submit(one)
    second = submit(other)  # sees the first under the lock: another robot
    assert other.fleet.tasks[first].assigned_to != other.fleet.tasks[second].assigned_to
