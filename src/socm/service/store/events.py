"""The event log: committing a command's events (and the request ids they name), reading
them back, and replaying the log into a fleet.

Events get their ``seq`` in commit order, with no gaps, so a reader that resumes
after the last ``seq`` it saw misses nothing.
"""

from __future__ import annotations

from typing import Any

import sqlalchemy as sa

from ...core.errors import InputError
from ...fleet import Event, EventType, Fleet
from .. import db
from .dialect import Dialect

__all__ = ["EventLog"]


class EventLog:
    """The ``events`` table, and ``requests`` beside it."""

    def __init__(self, dialect: Dialect):
        self.dialect = dialect

    def append(self, conn: sa.Connection, new: list[Event], last: int) -> int:
        """Insert ``new`` after the log's ``last`` seq; returns the new last seq. The
        caller holds the write lock and knows the log's end: numbering here (not by the
        database's sequence, which may skip after a rollback) keeps ``seq`` gap-free and
        spares a RETURNING round trip."""
        if not new:
            return last
        conn.execute(db.events.insert(), [
            {"seq": last + i, "type": e.type, "time": e.time, "robot": e.robot, "task": e.task,
             "reason": e.reason, "data": e.data} for i, e in enumerate(new, 1)])
        asked = [{"key": db.request_key(e.data["request_id"]), "task": e.task} for e in new
                 if e.type == "task_submitted" and e.data.get("request_id") is not None]
        if asked:
            conn.execute(db.requests.insert(), asked)
        return last + len(new)

    def last_seq(self, conn: sa.Connection) -> int:
        """The log's last ``seq`` (0 when empty)."""
        return conn.execute(sa.select(sa.func.max(db.events.c.seq))).scalar() or 0

    def newer_than(self, conn: sa.Connection, seq: int) -> bool:
        """May the log hold events after ``seq`` (another process committed them)?"""
        return self.dialect.newer_than(conn, seq)

    def read(self, conn: sa.Connection, after: int = 0, task: str | None = None,
             limit: int | None = None) -> list[Event]:
        """Events with ``seq`` above ``after`` (of one ``task``), oldest first."""
        return [_event(row) for row in self.dialect.events(conn, after, task, limit)]

    def replay(self, conn: sa.Connection, fleet: Fleet, after: int = 0) -> None:
        """Apply the log after ``after`` to ``fleet``, oldest first (read as it is
        applied)."""
        for row in conn.execute(sa.select(db.events).where(db.events.c.seq > after)
                                .order_by(db.events.c.seq)):
            fleet.apply(_event(row))

    def last_model_id(self, conn: sa.Connection, otherwise: int | None = None) -> int:
        """The model the latest ``model_changed`` event switched to (``otherwise``, a
        snapshot's, when compaction left none)."""
        data = conn.execute(sa.select(db.events.c.data).where(
            db.events.c.type == "model_changed").order_by(db.events.c.seq.desc())
            .limit(1)).scalar()
        if data is None:
            if otherwise is None:  # (compacted away, and the snapshot unreadable)
                raise InputError("the event log was compacted and no snapshot of it can "
                                 "be read: restore the database from a backup", ("db",),
                                 code="invalid_input")
            return otherwise
        return int(data["model_id"])

    def request_task(self, conn: sa.Connection, request_id: str) -> str | None:
        """The task ``request_id`` made, from the ``requests`` table."""
        return self.dialect.request_task(conn, db.request_key(request_id))


def _event(row: Any) -> Event:
    return Event(EventType(row.type), row.time, row.robot, row.task, row.reason,
                 dict(row.data), row.seq)
