"""Tokens' lifetimes: revoked in any process, refused by every process within a second;
expired by the clock; their last use written now and then, never on each request; the
schema of a database made before (0003) upgraded in place."""

from __future__ import annotations

import time

import httpx
import pytest
import sqlalchemy as sa
from cli_helpers import run
from fastapi.testclient import TestClient
from service_helpers import PAPER_ROBOTS, Clock, Server

from socm.core.errors import InputError
from socm.service import FleetStore, create_app
from socm.service import db as tables
from socm.service.auth import hash_token
from socm.service.migrations import upgrade
from socm.service.store.tokens import REFRESH, USE_EVERY, parse_duration

BOUND = 1.0  # seconds: every process refuses a revoked token within this (issue 20)


class Served:
    """A store on a test clock, and an app over it."""

    def __init__(self, db: str, model_file):
        self.clock = Clock()
        self.store = FleetStore(db, clock=self.clock)
        self.admin = self.store.open(model_file.read_bytes(), "paper.npz")
        self.http = TestClient(create_app(self.store, sweep_every=3600))
        self.http.__enter__()

    def me(self, token: str) -> httpx.Response:
        return self.http.get("/me", headers={"Authorization": f"Bearer {token}"})

    def close(self) -> None:
        self.http.__exit__(None, None, None)
        self.store.close()


@pytest.fixture
def served(tmp_path, paper_file):
    svc = Served(f"sqlite:///{tmp_path / 'fleet.db'}", paper_file)
    yield svc
    svc.close()


def refused(r: httpx.Response, says: str) -> None:
    assert r.status_code == 401, r.text
    body = r.json()
    assert body["code"] == "unauthorized" and body["loc"] == ["authorization"]
    assert says in body["message"]


def test_a_token_revoked_here_is_refused_at_once(served):
    token = served.store.create_token("operator", name="ops")
    assert served.me(token).json() == {"name": "ops", "role": "operator", "robot": None}
    (revoked,) = served.store.revoke_tokens("ops")
    assert revoked["state"] == "revoked" and revoked["prefix"] == token[:13]
    refused(served.me(token), "the token was revoked at 2027-01-15T08:00:00Z")
    assert served.me(served.admin).status_code == 200  # the others still work


def test_a_token_revoked_or_deleted_by_another_process_is_refused_within_a_second(
        served, tmp_path):
    other = FleetStore(served.store.url)  # as `socm token revoke` is: another process
    try:
        token = other.create_token("operator", name="ops")
        gone = other.create_token("viewer", name="gone")
        for t in (token, gone):
            assert served.me(t).status_code == 200  # read, and held in memory
        other.revoke_tokens(token[:13])  # by its prefix, as `socm token list` shows it
        with other.write_engine.begin() as conn:  # a row deleted by hand, too
            conn.execute(tables.tokens.delete().where(tables.tokens.c.hash == hash_token(gone)))
        deadline = time.monotonic() + BOUND
        while time.monotonic() < deadline and (served.me(token).status_code == 200
                                               or served.me(gone).status_code == 200):
            time.sleep(0.02)
        refused(served.me(token), "revoked")
        refused(served.me(gone), "not known")
        assert served.me(served.admin).status_code == 200
    finally:
        other.close()


def test_a_token_is_trusted_from_memory_for_half_a_second_then_read_again(served):
    token = served.store.create_token("viewer")
    now = [100.0]
    served.store.tokens.monotonic = lambda: now[0]
    assert served.store.principal(token).role == "viewer"  # reads the table
    assert served.store.known_principal(token) is not None  # from memory, no I/O
    now[0] += REFRESH
    assert served.store.known_principal(token) is None  # too old: look in the database
    assert served.store.principal(token).role == "viewer"
    assert served.store.known_principal(token) is not None


def test_an_expired_token_is_refused_by_the_clock(served):
    token = served.store.create_token("operator", expires=parse_duration("15m"))
    assert served.me(token).status_code == 200
    served.clock.advance(15 * 60 - 1)
    assert served.me(token).status_code == 200
    served.clock.advance(1)
    refused(served.me(token), "the token expired at 2027-01-15T08:15:00Z")
    (row,) = [r for r in served.store.list_tokens() if r["role"] == "operator"]
    assert row["state"] == "expired" and row["expires"] == served.clock.now


def test_durations(served):
    assert [parse_duration(t) for t in ("30d", "12h", "15m", "90s", "2w", " 1D ")] == [
        30 * 86400, 12 * 3600, 900, 90, 14 * 86400, 86400]
    for bad in ("", "30", "d", "1.5h", "-1d", "30 days", "3x", "1h30m"):
        with pytest.raises(InputError, match="is not a duration") as caught:
            parse_duration(bad)
        assert caught.value.loc == ("expires",)
    for bad in ("0d", "3651d"):
        with pytest.raises(InputError, match="at most 3650d") as caught:
            parse_duration(bad)
        assert caught.value.code == "out_of_range"


def test_last_use_is_kept_in_memory_and_written_at_most_once_a_minute(served):
    token = served.store.create_token("viewer", name="v")
    updates = []

    def count(conn, cursor, statement, *args):
        if statement.lstrip().upper().startswith("UPDATE TOKENS"):
            updates.append(statement)

    sa.event.listen(served.store.write_engine, "before_cursor_execute", count)
    for _ in range(50):
        assert served.me(token).status_code == 200
    assert updates == []  # no request writes to be authenticated

    def last_used() -> float | None:
        return next(r["last_used"] for r in served.store.list_tokens() if r["name"] == "v")

    assert last_used() == served.clock.now  # (the pending use, shown before it is written)
    served.store.sweep()
    assert len(updates) == 1
    first = served.clock.now
    served.clock.advance(USE_EVERY - 1)
    served.me(token)
    served.store.sweep()
    assert len(updates) == 1 and last_used() == first  # within the minute: nothing to write
    served.clock.advance(1)
    served.me(token)
    served.store.sweep()
    assert len(updates) == 2 and last_used() == first + USE_EVERY
    with served.store.read_engine.connect() as conn:
        assert conn.execute(sa.select(tables.tokens.c.last_used).where(
            tables.tokens.c.name == "v")).scalar() == first + USE_EVERY


def test_a_robot_token_names_a_robot_of_the_fleet_by_the_name_rule(served):
    token = served.store.create_token("robot", "  Robot #1 ")  # trimmed, as the fleet does
    assert served.me(token).json()["robot"] == "Robot #1"
    for bad, says in (("", "must not be empty"), ("\t", "must not be empty"),
                      ("a\tb", "control character"), ("x" * 300, "300 characters long"),
                      ("Robot #9", "unknown robot 'Robot #9'")):
        with pytest.raises(InputError, match=says) as caught:
            served.store.create_token("robot", bad)
        assert caught.value.loc == ("robot",)
    with pytest.raises(InputError, match="names its robot"):
        served.store.create_token("operator", "Robot #1")


def test_revoke_names_one_token_or_says_why_not(served):
    a = served.store.create_token("viewer")
    b = served.store.create_token("viewer")
    with pytest.raises(InputError, match="2 tokens match 'viewer'") as caught:
        served.store.revoke_tokens("viewer")
    assert caught.value.code == "conflict" and a[:13] in str(caught.value)
    assert served.store.revoke_tokens(a[5:13])[0]["prefix"] == a[:13]  # without socm_
    assert served.store.revoke_tokens(b)[0]["prefix"] == b[:13]  # the whole token
    with pytest.raises(InputError, match="already revoked"):
        served.store.revoke_tokens(b[:13])
    with pytest.raises(InputError, match="no token is named or starts with 'nobody'") as caught:
        served.store.revoke_tokens("nobody")
    assert caught.value.code == "not_found"
    for t in (a, b):
        refused(served.me(t), "revoked")


def _old_database(url: str, token: str) -> None:
    """A database as socm made it at schema 0003: its tables, and a token row."""
    engine = sa.create_engine(url)
    with engine.begin() as conn:
        upgrade(conn, "0003")
        conn.execute(sa.text("INSERT INTO tokens (hash, role, robot, name, created) "
                             "VALUES (:h, 'admin', NULL, 'old admin', 1.0)"),
                     {"h": hash_token(token)})
        assert sa.inspect(conn).get_columns("tokens")[-1]["name"] == "created"
    engine.dispose()


def _upgrades_in_place(url: str, paper_file) -> None:
    old = "socm_" + "A" * 43
    _old_database(url, old)
    store = FleetStore(url)
    try:
        assert store.open(paper_file.read_bytes(), "paper.npz") is None  # it has a token
        assert store.principal(old).name == "old admin"
        (row,) = store.list_tokens()
        assert row["prefix"] is None and row["state"] == "active" and row["created"] == 1.0
        new = store.create_token("operator", expires=60.0)
        assert [r["prefix"] for r in store.list_tokens()] == [None, new[:13]]
        store.revoke_tokens("old admin")
        with pytest.raises(InputError, match="revoked"):
            store.principal(old)
        assert store.principal(new).role == "operator"
    finally:
        store.close()


def test_a_database_of_schema_0003_upgrades_and_its_tokens_still_work(tmp_path, paper_file):
    _upgrades_in_place(f"sqlite:///{tmp_path / 'old.db'}", paper_file)


@pytest.mark.postgres
def test_a_postgresql_database_of_schema_0003_upgrades(paper_file, postgres):
    pg, _ = postgres
    _upgrades_in_place(pg.database("tokens_0003"), paper_file)


@pytest.mark.slow
def test_two_serve_processes_refuse_a_token_revoked_with_the_cli_within_a_second(
        tmp_path, paper_file, capsys):
    db = f"sqlite:///{tmp_path / 'fleet.db'}"
    first = Server(paper_file, db, tmp_path).start()
    second = Server(paper_file, db, tmp_path).start()
    try:
        assert first.token is not None and second.token is None  # one new database
        code, out, _ = run(capsys, "token", "create", "--db", db, "--role", "robot",
                           "--robot", PAPER_ROBOTS[0], "--expires", "1h")
        assert code == 0
        token = out.strip().splitlines()[-1]
        auth = {"Authorization": f"Bearer {token}"}

        def status(server: Server) -> int:
            return httpx.get(f"{server.url}/me", headers=auth, timeout=5).status_code

        assert [status(first), status(second)] == [200, 200]  # each holds it in memory
        code, out, err = run(capsys, "token", "revoke", "--db", db, token[:13])
        assert code == 0, err
        assert out == f"revoked robot token '{PAPER_ROBOTS[0]}' ({token[:13]})\n"
        deadline = time.monotonic() + BOUND
        answers = [200, 200]
        while time.monotonic() < deadline and answers != [401, 401]:
            answers = [status(first), status(second)]
        assert answers == [401, 401]
        for server in (first, second):
            assert httpx.get(f"{server.url}/me", timeout=5, headers={
                "Authorization": f"Bearer {first.token}"}).status_code == 200
    finally:
        first.kill()
        second.kill()


def test_open_event_streams_of_a_revoked_token_end_within_a_second(served):
    token = served.store.create_token("viewer", name="watcher")
    auth = {"Authorization": f"Bearer {token}"}
    with served.http.websocket_connect("/events", headers=auth) as ws:
        assert ws.receive_json()["seq"] == 1  # following
        served.store.revoke_tokens("watcher")
        start = time.monotonic()
        while True:  # events until the stream says why it ends
            message = ws.receive_json()
            if "code" in message:
                break
        assert message["code"] == "unauthorized" and time.monotonic() - start < BOUND + 1
    token = served.store.create_token("viewer", name="reader")
    with served.http.stream("GET", "/events", headers={"Authorization": f"Bearer {token}",
                                                       "Accept": "text/event-stream"}
                            ) as sse:
        lines = sse.iter_lines()
        assert next(lines).startswith("id: ")
        served.store.revoke_tokens("reader")
        rest = list(lines)  # the stream ends by itself
    assert "event: error" in rest and any('"code": "unauthorized"' in line for line in rest)
