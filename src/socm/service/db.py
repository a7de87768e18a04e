"""The service's tables and database engines (SQLAlchemy 2 Core).

The event log is the truth: ``events`` holds every change of the fleet, in
the order it was committed (``seq``); a process rebuilds its fleet by
replaying it. Beside it: ``requests`` (a task's ``request_id``, so a retry
finds a task the fleet no longer holds in memory), ``heartbeats`` (a robot's
last report, which needs no event when nothing else changed), ``tokens``
(hashes only) and ``models`` (the model files served, newest last).
"""

from __future__ import annotations

import hashlib

import sqlalchemy as sa

from ..core.errors import InputError

__all__ = ["checkpoint", "connect", "events", "heartbeats", "metadata", "models", "request_key",
           "requests", "tokens"]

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
)
tokens = sa.Table(
    "tokens", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("hash", sa.String(64), nullable=False, unique=True),
    sa.Column("role", sa.String(16), nullable=False),
    sa.Column("robot", sa.String(200)),
    sa.Column("name", sa.String(200), nullable=False),
    sa.Column("created", sa.Float, nullable=False),
)
models = sa.Table(
    "models", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("created", sa.Float, nullable=False),
    sa.Column("sha256", sa.String(64), nullable=False),
    sa.Column("label", sa.Text, nullable=False),
    sa.Column("data", sa.LargeBinary, nullable=False),
)


def request_key(request_id: str) -> str:
    """A request id as the ``requests`` table keys it: its SHA-256, in hex. Any id a
    client may send is stored, in a fixed width (PostgreSQL's text takes no NUL)."""
    return hashlib.sha256(request_id.encode("utf-8", "surrogatepass")).hexdigest()


def connect(url: str) -> tuple[sa.Engine, sa.Engine]:
    """Engines for ``url``: one for writes, one for reads (the same on PostgreSQL).

    SQLite: WAL (readers never wait for the writer), ``synchronous=NORMAL``
    (a commit survives the process being killed; only a power cut can lose
    the last ones), and writes that take the write lock at ``BEGIN``
    (``BEGIN IMMEDIATE``), so two processes never interleave a
    read-then-write. Commits do not checkpoint the WAL (the commit a
    checkpoint lands on would wait for it); the service's sweeper does, every
    second (:meth:`~socm.service.store.FleetStore.checkpoint`).
    """
    try:
        parsed = sa.engine.make_url(url)
    except sa.exc.ArgumentError:
        raise InputError(f"not a database URL: {url!r} (e.g. sqlite:///socm-fleet.db or "
                         "postgresql+psycopg://user@host/db)", ("--db",),
                         code="invalid_input") from None
    backend = parsed.get_backend_name()
    if backend == "sqlite":
        write = sa.create_engine(parsed, connect_args={"timeout": 30})
        read = sa.create_engine(parsed, connect_args={"timeout": 30})
        for engine, immediate in ((write, True), (read, False)):
            _sqlite_setup(engine, immediate)
        return write, read
    if backend == "postgresql":
        if parsed.get_driver_name() not in ("psycopg", "psycopg2"):
            parsed = parsed.set(drivername="postgresql+psycopg")
        write = sa.create_engine(parsed, pool_pre_ping=True, pool_size=4, max_overflow=4)
        # reads are single statements: autocommit spares each a BEGIN and a ROLLBACK
        read = sa.create_engine(parsed, pool_pre_ping=True, pool_size=4, max_overflow=4,
                                isolation_level="AUTOCOMMIT")
        return write, read
    raise InputError(f"database {backend!r} is not supported: use sqlite:///PATH or "
                     "postgresql+psycopg://...", ("--db",), code="invalid_choice")


def _sqlite_setup(engine: sa.Engine, immediate: bool) -> None:
    @sa.event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection, record):
        dbapi_connection.isolation_level = None  # we say when transactions begin
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA synchronous=NORMAL")
        cursor.execute("PRAGMA busy_timeout=30000")
        if immediate:
            cursor.execute("PRAGMA wal_autocheckpoint=0")
        cursor.close()

    if immediate:
        @sa.event.listens_for(engine, "begin")
        def _on_begin(connection):
            # through the driver: this runs before every write, and SQLAlchemy's
            # execution machinery costs ten times the statement
            connection.connection.driver_connection.execute("BEGIN IMMEDIATE")


def checkpoint(engine: sa.Engine) -> None:
    """Copy SQLite's WAL into the database without blocking writers (``PASSIVE``);
    nothing to do on PostgreSQL."""
    if engine.dialect.name == "sqlite":
        with engine.connect() as conn:
            conn.exec_driver_sql("PRAGMA wal_checkpoint(PASSIVE)")
