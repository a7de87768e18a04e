"""The service's tables (SQLAlchemy 2 Core), as the migrations build them.

The event log is the truth: ``events`` holds every change of the fleet, in
the order it was committed (``seq``); a process rebuilds its fleet from the
latest of the ``snapshots`` and the events after it (or the whole log). Beside
it: ``requests`` (a task's ``request_id``, so a retry finds a task the fleet no
longer holds in memory), ``heartbeats`` (a robot's last report, its battery and
location: current state, which needs no event), ``tokens``
(hashes only, and a short prefix to name a token by; revoked ones stay listed),
``models`` (the model files served, newest last) and ``transports`` (what a
transport's leading process sees, such as the VDA 5050 vehicles, for any process
to answer). The engines that reach them are each backend's dialect's
(:mod:`socm.service.store.dialect`).
"""

from __future__ import annotations

import hashlib

import sqlalchemy as sa

__all__ = ["events", "heartbeats", "metadata", "models", "request_key", "requests",
           "snapshots", "tokens", "transports"]

metadata = sa.MetaData()

# SQLite gives a rowid alias only to INTEGER PRIMARY KEY; PostgreSQL wants a BIGINT.
_Seq = sa.BigInteger().with_variant(sa.Integer(), "sqlite")

events = sa.Table(
    "events", metadata,
    sa.Column("seq", _Seq, primary_key=True, autoincrement=True),
    sa.Column("type", sa.String(40), nullable=False),
    sa.Column("time", sa.Float, nullable=False),
    sa.Column("robot", sa.String(200)),
    sa.Column("task", sa.String(40), index=True),  # a task read back by its events
    sa.Column("reason", sa.Text, nullable=False),
    sa.Column("data", sa.JSON, nullable=False),
)
requests = sa.Table(
    "requests", metadata,
    sa.Column("key", sa.String(64), primary_key=True),  # request_key(request_id)
    sa.Column("task", sa.String(40), nullable=False),
)
heartbeats = sa.Table(
    "heartbeats", metadata,
    sa.Column("robot", sa.String(200), primary_key=True),
    sa.Column("last_report", sa.Float, nullable=False),
    sa.Column("battery", sa.Float, nullable=True),  # as last reported (0005)
    sa.Column("location", sa.JSON, nullable=True),
)
#: The fleet's state as of the event ``seq`` (:mod:`socm.fleet.snapshot`, as JSON text:
#: encoded outside the fleet's lock), the newest last; any may be deleted.
snapshots = sa.Table(
    "snapshots", metadata,
    sa.Column("seq", _Seq, primary_key=True, autoincrement=False),
    sa.Column("time", sa.Float, nullable=False),
    sa.Column("data", sa.Text, nullable=False),
)
tokens = sa.Table(
    "tokens", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("hash", sa.String(64), nullable=False, unique=True),
    sa.Column("role", sa.String(16), nullable=False),
    sa.Column("robot", sa.String(200)),
    sa.Column("name", sa.String(200), nullable=False),
    sa.Column("created", sa.Float, nullable=False),
    sa.Column("prefix", sa.String(16)),  # the token's first characters (none before 0004)
    sa.Column("expires", sa.Float),  # no use at or after (unix seconds; none: never)
    sa.Column("revoked", sa.Float),  # when it was revoked (none: it was not)
    sa.Column("last_used", sa.Float),  # about when it was last used (to the minute)
)
models = sa.Table(
    "models", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("created", sa.Float, nullable=False),
    sa.Column("sha256", sa.String(64), nullable=False),
    sa.Column("label", sa.Text, nullable=False),
    sa.Column("data", sa.LargeBinary, nullable=False),
)

transports = sa.Table(
    "transports", metadata,
    sa.Column("name", sa.String(40), primary_key=True),
    sa.Column("updated", sa.Float, nullable=False),
    sa.Column("data", sa.JSON, nullable=False),
)


def request_key(request_id: str) -> str:
    """A request id as the ``requests`` table keys it: its SHA-256, in hex. Any id a
    client may send is stored, in a fixed width (PostgreSQL's text takes no NUL)."""
    return hashlib.sha256(request_id.encode("utf-8", "surrogatepass")).hexdigest()
