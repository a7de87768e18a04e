"""Snapshots of the fleet (the ``snapshots`` table) and compaction of the log.

A snapshot is the fleet's state as of an event's ``seq``
(:mod:`socm.fleet.snapshot`), written by the sweeper every
:data:`SNAPSHOT_EVENTS` events or :data:`SNAPSHOT_SECONDS` seconds with any
new event, off the request path; start-up and a rebuild load the latest and
replay only the events after it. The log stays the truth: snapshots may be
deleted (the whole log is replayed then), and one that cannot be read is passed
over. Compaction (``socm db compact --keep 30d``) deletes events older than a
duration that the latest snapshot stands for, and the older snapshots.
"""

from __future__ import annotations

import json
from typing import Any

import sqlalchemy as sa

from .. import db

__all__ = ["SNAPSHOT_EVENTS", "SNAPSHOT_SECONDS", "Snapshots"]

#: A snapshot every this many events, or this many seconds when any event came: a
#: start-up replays at most about that many (1.5 s), and a busy fleet (600 events a
#: second) takes one every few minutes.
SNAPSHOT_EVENTS, SNAPSHOT_SECONDS = 100_000, 600.0


class Snapshots:
    """The ``snapshots`` table, and the latest this process knows of."""

    def __init__(self) -> None:
        self.seq = 0  # the latest snapshot's seq, as this process knows it
        self.at = 0.0  # when this process last wrote or read one (its clock)

    def latest(self, conn: sa.Connection) -> dict[str, Any] | None:
        """The newest snapshot's data (``None``: none, or none this socm can parse)."""
        row = conn.execute(sa.select(db.snapshots.c.seq, db.snapshots.c.data)
                           .order_by(db.snapshots.c.seq.desc()).limit(1)).first()
        if row is None:
            return None
        self.seq = max(self.seq, int(row.seq))
        try:
            data = json.loads(row.data)
        except ValueError:
            return None
        return data if isinstance(data, dict) else None

    @staticmethod
    def encode(data: dict[str, Any]) -> str:
        """``data`` (a snapshot) as JSON, a robot or task at a time: each call of the
        encoder is short, so the thread that encodes lets the others run between (one
        call for thousands of tasks would hold the interpreter for tens of ms)."""
        def part(key: str, value: Any) -> str:
            if key in ("robots", "tasks"):
                return "[" + ",".join(json.dumps(v, separators=(",", ":")) for v in value) + "]"
            return json.dumps(value, separators=(",", ":"))
        return "{" + ",".join(f"{json.dumps(k)}:{part(k, v)}" for k, v in data.items()) + "}"

    def insert(self, conn: sa.Connection, seq: int, now: float, text: str) -> None:
        """Keep ``text`` (a snapshot's JSON) as the snapshot of ``seq``; one of that seq
        already kept stays (it holds the same)."""
        if conn.execute(sa.select(db.snapshots.c.seq).where(db.snapshots.c.seq == seq)
                        ).first() is None:
            conn.execute(db.snapshots.insert(), {"seq": seq, "time": now, "data": text})
        self.seq, self.at = max(self.seq, seq), now

    def compact(self, conn: sa.Connection, before: float) -> dict[str, int]:
        """Delete the events before the time ``before`` up to the latest snapshot's (not
        the one it names), and every older snapshot."""
        latest = conn.execute(sa.select(sa.func.max(db.snapshots.c.seq))).scalar()
        if latest is None:
            return {"events": 0, "snapshots": 0}
        events = conn.execute(db.events.delete().where(
            db.events.c.seq < latest, db.events.c.time < before)).rowcount
        snapshots = conn.execute(db.snapshots.delete().where(
            db.snapshots.c.seq < latest)).rowcount
        return {"events": int(events), "snapshots": int(snapshots)}
