"""Snapshots and compaction on a real database: a store opened again from the latest
snapshot and the events after it holds the fleet the whole log gives (and replays only
that tail); a snapshot that cannot be read is passed over; ``socm db compact`` deletes
old events up to the latest snapshot, never one after it, and a task whose events went
is no longer found once it has left memory."""

from __future__ import annotations

import pytest
import sqlalchemy as sa
from cli_helpers import error_line, run

from socm import InputError
from socm.fleet import FleetError
from socm.fleet.snapshot import take
from socm.service import FleetStore, db
from socm.service import store as store_module
from socm.service.store import events as event_log


@pytest.fixture
def url(tmp_path, paper_file):
    url = f"sqlite:///{tmp_path / 'fleet.db'}"
    store = FleetStore(url)
    store.open(paper_file.read_bytes(), "paper.npz")
    for name in ("Robot #1", "Robot #2", "Robot #3"):
        store.report(name, status="idle")
    store.close()
    return url


def work(store: FleetStore, n: int) -> list[str]:
    """``n`` tasks submitted, each started and completed when dispatched."""
    ids = []
    for _ in range(n):
        task = store.write(lambda fleet, now: (lambda t: (t[0].id, t[1]))(
            fleet.submit("Door", now)))
        ids.append(task)
        if store.fleet.tasks[task].status == "dispatched":
            store.write(lambda fleet, now, t=task: (None, fleet.complete(t, now)))
    return ids


def state(store: FleetStore) -> dict:
    out = take(store.fleet)
    for robot in out["robots"]:  # (heard on each store's own clock)
        robot.pop("last_report")
    return out


def rows(url: str, table: sa.Table) -> int:
    with sa.create_engine(url).connect() as conn:
        return conn.execute(sa.select(sa.func.count()).select_from(table)).scalar_one()


def test_a_store_opened_again_replays_only_the_events_after_its_snapshot(url, monkeypatch):
    store = FleetStore(url)
    store.open()
    work(store, 30)
    at = store.save_snapshot()
    work(store, 5)
    store.close()

    replayed = []
    real = event_log.EventLog.replay
    monkeypatch.setattr(event_log.EventLog, "replay",
                        lambda self, conn, fleet, after=0: (replayed.append(after),
                                                            real(self, conn, fleet, after)))
    again = FleetStore(url)
    again.open()
    assert replayed == [at] and again.fleet.seq > at
    with sa.create_engine(url).begin() as conn:  # the log is the truth: no snapshot
        conn.execute(db.snapshots.delete())
    whole = FleetStore(url)
    whole.open()
    assert replayed == [at, 0]
    assert state(again) == state(whole)
    again.close()
    whole.close()


def test_a_snapshot_that_cannot_be_read_is_passed_over(url, caplog):
    store = FleetStore(url)
    store.open()
    work(store, 3)
    seq = store.fleet.seq
    store.close()
    with sa.create_engine(url).begin() as conn:
        conn.execute(db.snapshots.insert(), {"seq": seq, "time": 0.0,
                                             "data": '{"version": 999}'})
    again = FleetStore(url)
    again.open()
    assert again.fleet.seq == seq and len(again.fleet.tasks) == 3
    assert "not read" in caplog.text
    again.close()


def test_compaction_deletes_old_events_up_to_the_snapshot_and_never_after(url, monkeypatch):
    store = FleetStore(url)
    store.open()
    first = work(store, 20)
    before = rows(url, db.events)
    gone = store.compact(0.0)  # (a snapshot first: the log grew since the latest)
    kept = rows(url, db.events)
    assert gone["events"] == before - kept and kept == 1  # the one the snapshot names
    assert store.fleet.task(first[-1]).status == "completed"  # still held in memory
    later = work(store, 2)
    store.close()

    monkeypatch.setattr(store_module, "KEEP_FINISHED", 3)  # (a short memory)
    again = FleetStore(url)  # from the snapshot and the two tasks after it
    again.open()
    assert again.fleet.task(later[-1]).status == "completed"
    assert first[0] not in again.fleet.tasks  # past 3 ended tasks: out of memory
    assert again.fleet.task(later[0]).status == "completed"  # read back from its events
    with pytest.raises(FleetError) as info:  # its events were compacted away
        again.fleet.task(first[0])
    assert info.value.code == "not_found" and "compacted" in str(info.value)
    again.close()


def test_socm_db_snapshot_and_compact_from_the_command_line(url, capsys):
    code, out, err = run(capsys, "db", "snapshot", "--db", url)
    assert code == 0 and out.startswith("snapshot of the fleet as of event ")
    code, out, err = run(capsys, "db", "compact", "--db", url, "--keep", "30d")
    assert (code, out.strip()) == (0, "deleted 0 event(s) and 0 older snapshot(s)")
    code, out, err = run(capsys, "db", "compact", "--db", url, "--keep", "soon")
    assert (code, out) == (2, "")
    assert error_line(err).startswith("socm: error: --keep: 'soon' is not a duration")


def test_a_compacted_log_whose_snapshot_cannot_be_read_is_one_error(url):
    store = FleetStore(url)
    store.open()
    work(store, 5)
    store.compact(0.0)
    store.close()
    with sa.create_engine(url).begin() as conn:
        conn.execute(db.snapshots.update().values(data='{"version": 999}'))
    again = FleetStore(url)
    with pytest.raises(InputError) as info:
        again.open()
    assert info.value.loc == ("db",) and "compacted" in str(info.value)
    again.close()


def test_a_process_left_behind_by_a_compaction_rebuilds_and_says_retry(url):
    ahead, behind = FleetStore(url), FleetStore(url)
    ahead.open()
    behind.open()
    work(ahead, 5)
    ahead.compact(0.0)  # what the other process had not read yet is gone
    work(ahead, 1)
    with pytest.raises(InputError) as info:
        behind.read(lambda fleet, now: None)
    assert info.value.code == "unavailable" and "compaction" in str(info.value)
    assert state(behind) == state(ahead)  # rebuilt from the snapshot and the tail
    assert behind.read(lambda fleet, now: fleet.seq) == ahead.fleet.seq  # the retry
    ahead.close()
    behind.close()
