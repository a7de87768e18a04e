"""``socm token create|list|revoke``: a database that is not there is refused (unless
``--init``), robot names go through the name rule and must be the fleet's, lifetimes are
checked, and no listing ever shows a token or its hash. Every error: one line, exit 2."""

from __future__ import annotations

import json

import pytest
from cli_helpers import error_line, run

from socm.service import FleetStore
from socm.service.auth import hash_token


@pytest.fixture
def fleet_db(tmp_path, paper_file) -> str:
    """A database ``socm serve`` made: the paper's fleet and its admin token."""
    url = f"sqlite:///{tmp_path / 'fleet.db'}"
    store = FleetStore(url)
    store.open(paper_file.read_bytes(), "paper.npz")
    store.close()
    return url


def made(out: str) -> str:
    token = out.strip().splitlines()[-1]
    assert token.startswith("socm_") and len(token) == 48
    return token


def test_create_refuses_a_database_that_is_not_there_unless_told_to_make_it(tmp_path,
                                                                              capsys):
    path = tmp_path / "typo.db"
    code, out, err = run(capsys, "token", "create", "--db", f"sqlite:///{path}",
                         "--role", "admin")
    assert (code, out) == (2, "")
    assert error_line(err) == (f"socm: error: --db: no database at '{path}': socm serve "
                               "MODEL --db URL makes one (a mistyped --db?)")
    assert not path.exists()  # nothing was made
    code, out, err = run(capsys, "token", "create", "--db", f"sqlite:///{path}",
                         "--role", "admin", "--init")
    assert code == 0, err
    made(out)
    assert path.exists()
    code, out, _ = run(capsys, "token", "list", "--db", f"sqlite:///{path}", "--json")
    assert [r["role"] for r in json.loads(out)] == ["admin"]


def test_a_missing_directory_or_a_foreign_file_is_said_plainly(tmp_path, capsys):
    for args in ((), ("--init",)):
        code, _, err = run(capsys, "token", "create", "--db",
                           f"sqlite:///{tmp_path / 'nowhere' / 'fleet.db'}", "--role",
                           "viewer", *args)
        assert code == 2
        assert error_line(err) == (f"socm: error: --db: the directory "
                                   f"'{tmp_path / 'nowhere'}' does not exist")
    (tmp_path / "notes.db").write_text("not a database at all, but long enough " * 50)
    code, _, err = run(capsys, "token", "list", "--db", f"sqlite:///{tmp_path / 'notes.db'}")
    assert code == 2
    assert error_line(err) == ("socm: error: --db: cannot open the database: file is not "
                               "a database")
    code, _, err = run(capsys, "token", "revoke", "--db", f"sqlite:///{tmp_path}", "x")
    assert code == 2
    assert error_line(err) == f"socm: error: --db: '{tmp_path}' is a directory, not a " \
                              "database file"


def test_create_refuses_an_empty_database_without_a_fleet(tmp_path, capsys):
    import sqlite3

    sqlite3.connect(tmp_path / "empty.db").close()  # a file, but no socm tables
    code, _, err = run(capsys, "token", "create", "--db", f"sqlite:///{tmp_path / 'empty.db'}",
                       "--role", "admin")
    assert code == 2
    assert error_line(err) == ("socm: error: --db: the database holds no socm fleet: socm "
                               "serve MODEL --db URL makes one (a mistyped --db?)")


@pytest.mark.parametrize(("robot", "says"), [
    ("", "--robot: a robot name must not be empty"),
    ("\t", "--robot: a robot name must not be empty"),
    ("Robot\t#1", "--robot: a robot name 'Robot\\t#1' holds the control character U+0009"),
    ("R" * 300, "--robot: a robot name is 300 characters long; the limit is 200"),
    ("Robot #9", "--robot: unknown robot 'Robot #9' (did you mean 'Robot #3'?); known "
                 "robots: Robot #1, Robot #2, Robot #3"),
])
def test_create_refuses_a_bad_or_unknown_robot(fleet_db, capsys, robot, says):
    code, out, err = run(capsys, "token", "create", "--db", fleet_db, "--role", "robot",
                         "--robot", robot)
    assert (code, out) == (2, "")
    assert error_line(err).startswith(f"socm: error: {says}")
    code, out, _ = run(capsys, "token", "list", "--db", fleet_db, "--json")
    assert [r["role"] for r in json.loads(out)] == ["admin"]  # nothing was made


def test_a_robot_token_is_for_the_robot_as_the_fleet_names_it(fleet_db, capsys):
    code, out, err = run(capsys, "token", "create", "--db", fleet_db, "--role", "robot",
                         "--robot", " Robot #2  ")
    assert code == 0, err
    code, out, _ = run(capsys, "token", "list", "--db", fleet_db, "--json")
    assert json.loads(out)[-1]["robot"] == "Robot #2"


def test_a_robot_token_on_a_database_with_no_fleet_yet(tmp_path, capsys):
    url = f"sqlite:///{tmp_path / 'new.db'}"
    code, _, err = run(capsys, "token", "create", "--db", url, "--role", "robot", "--robot",
                       "Robot #1", "--init")
    assert code == 2
    assert error_line(err) == ("socm: error: --robot: the database serves no fleet yet, so "
                               "no robot 'Robot #1': socm serve MODEL --db URL seeds it")
    assert not (tmp_path / "new.db").exists()


@pytest.mark.parametrize(("value", "says"), [
    ("30", "'30' is not a duration: give a whole number and a unit (s, m, h, d or w), "
           "e.g. 30d, 12h or 15m"),
    ("1.5d", "'1.5d' is not a duration: give a whole number and a unit (s, m, h, d or w), "
             "e.g. 30d, 12h or 15m"),
    ("-3d", "'-3d' is not a duration: give a whole number and a unit (s, m, h, d or w), "
            "e.g. 30d, 12h or 15m"),
    ("0m", "a token's lifetime must be more than none and at most 3650d, got 0m"),
    ("99999d", "a token's lifetime must be more than none and at most 3650d, got 99999d"),
])
def test_create_refuses_a_bad_lifetime(fleet_db, capsys, value, says):
    code, out, err = run(capsys, "token", "create", "--db", fleet_db, "--role", "viewer",
                         "--expires", value)
    assert (code, out) == (2, "")
    assert error_line(err) == f"socm: error: --expires: {says}"


def test_list_shows_every_token_and_never_a_secret(fleet_db, capsys):
    tokens = []
    for args in (("--role", "operator", "--name", "ops", "--expires", "30d"),
                 ("--role", "robot", "--robot", "Robot #1"), ("--role", "viewer")):
        code, out, err = run(capsys, "token", "create", "--db", fleet_db, *args)
        assert code == 0, err
        tokens.append(made(out))
    run(capsys, "token", "revoke", "--db", fleet_db, "viewer")
    code, table, _ = run(capsys, "token", "list", "--db", fleet_db)
    assert code == 0
    code, listed, _ = run(capsys, "token", "list", "--db", fleet_db, "--json")
    assert code == 0
    for token in tokens:
        for shown in (table, listed):
            assert token not in shown and hash_token(token) not in shown
            assert token[13:21] not in shown  # nothing of the secret part
        assert token[:13] in table  # the prefix, to revoke by
    rows = json.loads(listed)
    assert [(r["name"], r["role"], r["robot"], r["state"]) for r in rows] == [
        ("admin", "admin", None, "active"), ("ops", "operator", None, "active"),
        ("Robot #1", "robot", "Robot #1", "active"), ("viewer", "viewer", None, "revoked")]
    assert set(rows[0]) == {"name", "role", "robot", "prefix", "created", "last_used",
                            "expires", "revoked", "state"}
    assert rows[1]["expires"].endswith("Z") and rows[0]["expires"] is None
    assert rows[3]["revoked"] is not None and rows[0]["last_used"] is None
    assert "4 token(s)" in table and "revoked" in table


def test_revoke_by_name_or_prefix(fleet_db, capsys):
    first = made(run(capsys, "token", "create", "--db", fleet_db, "--role", "viewer")[1])
    second = made(run(capsys, "token", "create", "--db", fleet_db, "--role", "viewer")[1])
    code, _, err = run(capsys, "token", "revoke", "--db", fleet_db, "viewer")
    assert code == 2
    assert error_line(err) == (f"socm: error: NAME|PREFIX: 2 tokens match 'viewer': 'viewer' "
                               f"({first[:13]}), 'viewer' ({second[:13]}); give a prefix, or "
                               "revoke them all with --all")
    code, out, _ = run(capsys, "token", "revoke", "--db", fleet_db, first[:13])
    assert (code, out) == (0, f"revoked viewer token 'viewer' ({first[:13]})\n")
    code, _, err = run(capsys, "token", "revoke", "--db", fleet_db, first[:13])
    assert code == 2 and "was already revoked, at" in error_line(err)
    code, out, _ = run(capsys, "token", "revoke", "--db", fleet_db, "viewer", "--all")
    assert (code, out) == (0, f"revoked viewer token 'viewer' ({second[:13]})\n")
    code, _, err = run(capsys, "token", "revoke", "--db", fleet_db, "socm_nothing")
    assert code == 2
    assert error_line(err) == ("socm: error: NAME|PREFIX: no token is named or starts with "
                               "'socm_nothing'; socm token list shows them")


@pytest.mark.postgres
def test_create_on_postgresql_needs_the_fleet_s_tables_unless_init(postgres, capsys):
    pg, _ = postgres
    url = pg.database("tokens_empty")
    code, _, err = run(capsys, "token", "create", "--db", url, "--role", "admin")
    assert code == 2
    assert error_line(err) == ("socm: error: --db: the database holds no socm fleet: socm "
                               "serve MODEL --db URL makes one (a mistyped --db?)")
    code, out, err = run(capsys, "token", "create", "--db", url, "--role", "admin", "--init")
    assert code == 0, err
    made(out)
    code, _, err = run(capsys, "token", "list", "--db", pg.url("no_such_db"))
    assert code == 2
    line = error_line(err)
    assert line.startswith("socm: error: --db: cannot open the database: ")
    assert 'database "no_such_db" does not exist' in line
