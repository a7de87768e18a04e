"""The database file under the service: removed, replaced or read-only, it is refused
with one clear error; no write is acknowledged that would be lost."""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys
import threading
import time

import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient
from service_helpers import Clock, until

from socm.service import FleetStore, create_app
from socm.service.store.locking import Guard, Unavailable


@pytest.fixture
def served(tmp_path, paper_file):
    path = tmp_path / "fleet.db"
    store = FleetStore(f"sqlite:///{path}", clock=Clock())
    admin = {"Authorization": f"Bearer {store.open(paper_file.read_bytes())}"}
    with TestClient(create_app(store, sweep_every=3600)) as http:
        assert http.post("/tasks", headers=admin, json={"task": "Door"}).status_code == 201
        yield http, admin, path
    store.close()


def _tasks_in(path) -> int:
    with sqlite3.connect(path) as conn:
        return conn.execute("SELECT count(*) FROM events WHERE type = 'task_submitted'"
                            ).fetchone()[0]


def test_a_removed_database_file_acknowledges_no_write(served):
    http, admin, path = served
    path.unlink()
    r = http.post("/tasks", headers=admin, json={"task": "PU"})
    assert r.status_code == 503
    body = r.json()
    assert body["code"] == "unavailable" and body["loc"] == ["database"]
    assert body["message"].startswith(f"the database file {path} was removed or replaced")
    assert http.get("/health").status_code == 200  # it answers, and says what is wrong


def test_a_replaced_database_file_acknowledges_no_write(served, tmp_path):
    http, admin, path = served
    shutil.copy(path, tmp_path / "copy.db")
    os.replace(tmp_path / "copy.db", path)  # another file under the same name
    r = http.post("/tasks", headers=admin, json={"task": "PU"})
    assert r.status_code == 503 and "removed or replaced" in r.json()["message"]
    assert _tasks_in(path) == 1  # the new file got nothing either


def test_a_read_only_database_is_refused_at_start_in_one_line(tmp_path, paper_file):
    path = tmp_path / "fleet.db"
    FleetStore(f"sqlite:///{path}").open(paper_file.read_bytes())
    url = f"sqlite:///file:{path}?mode=ro&uri=true"
    done = subprocess.run([sys.executable, "-m", "socm", "serve", str(paper_file), "--db",
                           url], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr == (f"socm: error: --db: {url}: the database is read-only (attempt "
                           "to write a readonly database); nothing was changed\n")


def test_a_database_become_read_only_says_so_rather_than_retry():
    refused = sa.exc.OperationalError("UPDATE ...", {}, sqlite3.OperationalError(
        "attempt to write a readonly database"))
    with pytest.raises(Unavailable) as caught, Guard():
        raise refused
    assert caught.value.message == ("the database is read-only (attempt to write a readonly "
                                    "database); nothing was changed")
    with pytest.raises(Unavailable, match="; retry$"), Guard():
        raise sa.exc.OperationalError("UPDATE ...", {}, sqlite3.OperationalError(
            "database is locked"))


def test_a_write_the_database_fails_is_read_back_apart_and_reads_are_never_held(
        tmp_path, paper_file, monkeypatch):
    """A commit that fails leaves the fleet in memory holding what was not committed:
    it is read back from the database in a thread, and meanwhile a read is refused at
    once (503, retry) instead of waiting out the read-back, however long the log."""
    store = FleetStore(f"sqlite:///{tmp_path / 'fleet.db'}")
    store.open(paper_file.read_bytes())
    store.report("Robot #2", status="idle")
    real_append, real_read_back = store.log.append, store._read_back
    reading = threading.Event()

    def full_disk(conn, new, last):
        real_append(conn, new, last)
        raise sa.exc.OperationalError("INSERT ...", {}, sqlite3.OperationalError(
            "database or disk is full"))

    def slow_read_back(conn):
        reading.set()
        time.sleep(1.0)  # (a long log)
        return real_read_back(conn)

    monkeypatch.setattr(store.log, "append", full_disk)
    monkeypatch.setattr(store, "_read_back", slow_read_back)
    with pytest.raises(Unavailable, match="retry$"):
        store.write(lambda fleet, now: (None, fleet.submit("Door", now)[1]))
    monkeypatch.setattr(store.log, "append", real_append)
    until("the read-back under way", reading.is_set, 10)
    t = time.monotonic()
    with pytest.raises(Unavailable, match="being read back") as caught:
        store.read(lambda fleet, now: fleet.seq)
    assert time.monotonic() - t < 0.2 and caught.value.code == "unavailable"
    robots = until("the fleet read back", lambda: _or_none(
        lambda: store.read(lambda fleet, now: (fleet.tasks, fleet.robots["Robot #2"]))), 10)
    tasks, robot = robots
    assert tasks == {} and (robot.status, robot.task) == ("idle", None)  # as committed
    door = store.write(lambda fleet, now: (lambda t: (t[0], t[1]))(fleet.submit("Door", now)))
    assert door.assigned_to == ["Robot #2"] and door.id == "task-1"
    store.close()


def _or_none(call):
    try:
        return call()
    except Unavailable:
        return None

