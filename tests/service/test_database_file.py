"""The database file under the service: removed, replaced or read-only, it is refused
with one clear error; no write is acknowledged that would be lost."""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys

import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient
from service_helpers import Clock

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
