"""What differs between the databases the store runs on: one :class:`Dialect` per backend.

:func:`dialect_for` picks :class:`SQLite` or :class:`PostgreSQL` once, from the
URL; the rest of the store asks it and never the backend's name. A dialect
makes the engines, takes the database-wide write lock, builds the upsert,
holds the driver-level fast paths of the hot path, checkpoints, says where the
store's calls run for async code (:class:`Inline`, :class:`OneThread`), and
makes the lock one process holds to lead (:class:`Leadership`: a job only one
process may do at a time, such as holding the fleet's MQTT session).
"""

from __future__ import annotations

import abc
import asyncio
import collections
import concurrent.futures
import contextlib
import fcntl
import functools
import json
import os
import sqlite3
import threading
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple, TypeVar

import sqlalchemy as sa
from sqlalchemy.dialects import postgresql, sqlite

from ...core.errors import InputError
from .. import db

__all__ = ["Dialect", "Inline", "Leadership", "OneThread", "PostgreSQL", "Runner", "SQLite",
           "dialect_for", "outcome_of", "unwrap"]

T = TypeVar("T")


def dialect_for(url: str) -> Dialect:
    """The dialect of the database at ``url`` (an :class:`InputError` for a URL that is
    not one, or names a database the store does not run on)."""
    try:
        parsed = sa.engine.make_url(url)
    except sa.exc.ArgumentError:
        raise InputError(f"not a database URL: {url!r} (e.g. sqlite:///socm-fleet.db or "
                         "postgresql+psycopg://user@host/db)", ("--db",),
                         code="invalid_input") from None
    backend = parsed.get_backend_name()
    for dialect in (SQLite, PostgreSQL):
        if dialect.backend == backend:
            return dialect(parsed)
    raise InputError(f"database {backend!r} is not supported: use sqlite:///PATH or "
                     "postgresql+psycopg://...", ("--db",), code="invalid_choice")


#: Most calls one write transaction of a :class:`OneThread` runner commits together.
MAX_BATCH = 64


class Runner(abc.ABC):
    """Where the store's blocking calls run when async code makes them."""

    @abc.abstractmethod
    async def __call__(self, method: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        """``method(*args, **kwargs)``."""

    @abc.abstractmethod
    async def batched(self, run: Callable[[list[Any]], list[Any]], item: Any) -> Any:
        """``run(items)[i]`` for this ``item``, where ``items`` may hold others' items
        waiting beside it for the same ``run`` (a group commit); an outcome that is an
        exception is raised to its caller alone."""

    @abc.abstractmethod
    def close(self) -> None:
        """Wait for the calls under way, and run no more."""


def unwrap(outcome: Any) -> Any:
    """``outcome``, raised when it is an exception (a batched call's outcome)."""
    if isinstance(outcome, BaseException):
        raise outcome
    return outcome


def outcome_of(call: Callable[[], Any]) -> Any:
    """What ``call()`` returns, or the exception it raises (:func:`unwrap` undoes it)."""
    try:
        return call()
    except BaseException as exc:
        return exc


class Inline(Runner):
    """At once, on the event loop."""

    async def __call__(self, method: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        return method(*args, **kwargs)

    async def batched(self, run: Callable[[list[Any]], list[Any]], item: Any) -> Any:
        return unwrap(run([item])[0])  # (nothing waits beside it: the loop is here)

    def close(self) -> None:
        """Nothing runs apart."""


class OneThread(Runner):
    """In one thread of the store's (its work is serial under the fleet's mutex anyway).
    Writes that queue up while the thread is busy are handed to their ``run``
    together, up to :data:`MAX_BATCH`: one transaction, one round of the
    database-wide lock and one commit for all of them."""

    def __init__(self) -> None:
        self._jobs: collections.deque[tuple[Any, Any, concurrent.futures.Future]] = \
            collections.deque()
        self._ready = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._work, name="socm-store", daemon=True)
        self._thread.start()

    async def __call__(self, method: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        return await self._put(None, functools.partial(method, *args, **kwargs))

    async def batched(self, run: Callable[[list[Any]], list[Any]], item: Any) -> Any:
        return await self._put(run, item)

    async def _put(self, run: Any, job: Any) -> Any:
        done: concurrent.futures.Future = concurrent.futures.Future()
        with self._ready:
            if self._closed:
                raise RuntimeError("the store's runner is closed")
            self._jobs.append((run, job, done))
            self._ready.notify()
        return await asyncio.wrap_future(done)

    def _work(self) -> None:
        while True:
            with self._ready:
                while not self._jobs and not self._closed:
                    self._ready.wait()
                if not self._jobs:
                    return
                run, job, done = self._jobs.popleft()
                together = [(job, done)]
                if run is not None and self._jobs:
                    # the other writes waiting come along, ahead of any reads between
                    # (requests in flight together: none was answered before another)
                    rest: collections.deque[tuple[Any, Any, concurrent.futures.Future]] = \
                        collections.deque()
                    for waiting in self._jobs:
                        if waiting[0] == run and len(together) < MAX_BATCH:
                            together.append((waiting[1], waiting[2]))
                        else:
                            rest.append(waiting)
                    self._jobs = rest
            # (a call whose caller has gone, a request canceled, is not made)
            together = [(item, f) for item, f in together if f.set_running_or_notify_cancel()]
            if not together:
                continue
            if run is None:  # (a call of its own)
                outcomes = [outcome_of(job)]
            else:
                outcomes = outcome_of(functools.partial(run, [item for item, _ in together]))
                if isinstance(outcomes, BaseException):  # (the batch as a whole: all told)
                    outcomes = [outcomes] * len(together)
            for (_, future), outcome in zip(together, outcomes, strict=True):
                if isinstance(outcome, BaseException):
                    future.set_exception(outcome)
                else:
                    future.set_result(outcome)

    def close(self) -> None:
        with self._ready:
            self._closed = True
            self._ready.notify()
        self._thread.join()


class Leadership(abc.ABC):
    """A lock one process of the fleet holds at a time, for as long as it lives: the
    others try again, and one of them takes it when the holder dies (its lock goes with
    its connection or its open file)."""

    @abc.abstractmethod
    def try_acquire(self) -> bool:
        """Take the lock if no process holds it; ``True`` once this one holds it."""

    @abc.abstractmethod
    def release(self) -> None:
        """Let another process take it."""


class Dialect(abc.ABC):
    """A backend: everything the store does differently on it."""

    #: The backend's name in SQLAlchemy URLs.
    backend: str

    def __init__(self, url: sa.URL):
        self.url = url

    @abc.abstractmethod
    def engines(self) -> tuple[sa.Engine, sa.Engine]:
        """Engines for the URL: one for writes, one for reads."""

    @abc.abstractmethod
    def runner(self) -> Runner:
        """Where the store's calls run for async code."""

    @abc.abstractmethod
    def lock(self, conn: sa.Connection) -> None:
        """Take the database-wide write lock, held to the commit, in the transaction
        ``conn`` has just begun: every process's writes are serial."""

    @abc.abstractmethod
    def insert(self, table: sa.Table) -> sqlite.Insert | postgresql.Insert:
        """The backend's INSERT into ``table``, which takes ON CONFLICT."""

    def upsert(self, table: sa.Table, columns: Sequence[str]) -> sa.Insert:
        """Insert rows into ``table``, a row whose key is taken updating its ``columns``."""
        insert = self.insert(table)
        return insert.on_conflict_do_update(index_elements=list(table.primary_key.columns),
                                            set_={c: insert.excluded[c] for c in columns})

    @abc.abstractmethod
    def newer_than(self, conn: sa.Connection, seq: int) -> bool:
        """May the event log hold events after ``seq``? Asked under the write lock, where
        the answer must be exact."""

    def notified_newer(self, seq: int) -> bool:
        """May the log hold events after ``seq``, as far as this process has been told
        without asking (``True``: ask, with :meth:`newer_than`)? Asked before every read."""
        return True

    def close(self) -> None:  # noqa: B027 (most dialects hold nothing more)
        """Let go of what the dialect holds beside the engines."""

    def saw(self, seq: int) -> None:  # noqa: B027 (asked exactly: nothing to note)
        """The log was read up to ``seq``, committed: :meth:`notified_newer` says so
        from now on (a notification may come later than a read of the same commit)."""

    def events(self, conn: sa.Connection, after: int, task: str | None,
               limit: int | None) -> list[Any]:
        """Rows of the event log with ``seq`` above ``after`` (of one ``task``), oldest
        first, each with ``seq``, ``type``, ``time``, ``robot``, ``task``, ``reason`` and
        ``data`` (a dict)."""
        query = sa.select(db.events).where(db.events.c.seq > after)
        if task is not None:
            query = query.where(db.events.c.task == task)
        return list(conn.execute(query.order_by(db.events.c.seq).limit(limit)))

    @abc.abstractmethod
    def request_task(self, conn: sa.Connection, key: str) -> str | None:
        """The task of the request keyed ``key`` (:func:`~socm.service.db.request_key`)."""

    @abc.abstractmethod
    def checkpoint(self, engine: sa.Engine) -> None:
        """Copy what the database logged ahead into its files, without blocking writers."""

    @abc.abstractmethod
    def leadership(self, job: str) -> Leadership:
        """The lock of ``job`` (one process of the fleet does it at a time)."""

    def missing(self, create: bool) -> str | None:
        """What keeps the URL from naming a database, said before connecting (``create``:
        one that would be made); ``None`` when a connection can tell."""
        return None


class SQLite(Dialect):
    """SQLite, in WAL mode. Its calls take tens of microseconds to a millisecond and
    never wait on a network, so the hot path goes through the driver and the calls run
    on the event loop."""

    backend = "sqlite"

    def __init__(self, url: sa.URL):
        super().__init__(url)
        self._file: tuple[int, int] | None = None  # (device, inode) at the first write
        # the change counter's connection: open for the process's life (a pooled
        # checkout costs four times the question, asked before every read)
        self._counter: sqlite3.Connection | None = None
        self._counter_lock = threading.Lock()

    def engines(self) -> tuple[sa.Engine, sa.Engine]:
        """WAL (readers never wait for the writer), ``synchronous=NORMAL`` (a commit
        survives the process being killed; only a power cut can lose the last ones).
        Commits do not checkpoint the WAL (the commit a checkpoint lands on would wait
        for it); the service's sweeper does, every second
        (:meth:`~socm.service.store.FleetStore.checkpoint`)."""
        write = sa.create_engine(self.url, connect_args={"timeout": 30})
        read = sa.create_engine(self.url, connect_args={"timeout": 30})
        for engine, writes in ((write, True), (read, False)):
            _sqlite_pragmas(engine, writes)
        return write, read

    def runner(self) -> Runner:
        # Handed to a thread, SQLite's calls cost more than they take (the threads
        # contend for the GIL, and a handoff can wait out its 5 ms switch interval:
        # p99 27 ms at 200 tasks/s, against 5 ms inline).
        return Inline()

    def lock(self, conn: sa.Connection) -> None:
        # BEGIN IMMEDIATE: the write lock at BEGIN, so two processes never interleave a
        # read-then-write (the driver begins nothing itself: isolation_level None).
        # Through the driver: this runs before every write, and SQLAlchemy's execution
        # machinery costs ten times the statement.
        _driver(conn).execute("BEGIN IMMEDIATE")
        self._same_file()

    def _same_file(self) -> None:
        """Refuse to write when the database's file was removed or replaced under the
        open connections (which would go on writing to the old, unlinked one: every
        acknowledged write lost at the next start). A ``stat``: microseconds."""
        path = self.url.database or ""
        if path in ("", ":memory:") or path.startswith("file:"):
            return
        try:
            st = os.stat(path)
            found: tuple[int, int] | None = (st.st_dev, st.st_ino)
        except FileNotFoundError:
            found = None
        if self._file is None and found is not None:
            self._file = found  # (the first write: the file it is)
        elif found != self._file:
            raise InputError(f"the database file {path} was removed or replaced while the "
                             "service ran; nothing was changed (restart the service on the "
                             "fleet's database file)", ("database",), code="unavailable")

    def insert(self, table: sa.Table) -> sqlite.Insert:
        return sqlite.insert(table)

    def newer_than(self, conn: sa.Connection, seq: int) -> bool:
        # Commits are serial, so the log's last seq says; asked through the driver
        # (microseconds, where SQLAlchemy's execution machinery costs a tenth of a ms).
        last = _driver(conn).execute("SELECT max(seq) FROM events").fetchone()[0]
        return last is not None and last > seq

    def notified_newer(self, seq: int) -> bool:
        # The log's last seq, on a connection kept open: a few microseconds. (Each
        # statement outside a transaction reads the latest commit of any process.)
        path = self.url.database or ""
        if path in ("", ":memory:") or path.startswith("file:"):
            return True  # (a connection of its own would be another database)
        with self._counter_lock:
            try:
                if self._counter is None:
                    self._counter = sqlite3.connect(path, timeout=30, isolation_level=None,
                                                    check_same_thread=False)
                last = self._counter.execute("SELECT max(seq) FROM events").fetchone()[0]
            except sqlite3.Error:  # (gone, or not yet made): the pooled path says
                if self._counter is not None:
                    self._counter.close()
                self._counter = None
                return True
        return last is not None and last > seq

    def close(self) -> None:
        with self._counter_lock:
            if self._counter is not None:
                self._counter.close()
                self._counter = None

    def request_task(self, conn: sa.Connection, key: str) -> str | None:
        row = _driver(conn).execute("SELECT task FROM requests WHERE key = ?",
                                    (key,)).fetchone()
        return None if row is None else row[0]

    def events(self, conn: sa.Connection, after: int, task: str | None,
               limit: int | None) -> list[Any]:
        # Through the driver: every follower reads here after every commit, and
        # SQLAlchemy's statement building and execution cost ten times the query.
        where, args = ("seq > ? AND task = ?", (after, task)) if task is not None else (
            "seq > ?", (after,))
        rows = _driver(conn).execute(
            f"SELECT seq, type, time, robot, task, reason, data FROM events WHERE {where} "
            "ORDER BY seq LIMIT ?", (*args, -1 if limit is None else limit)).fetchall()
        return [_Row(seq, kind, time, robot, task_id, reason, json.loads(data))
                for seq, kind, time, robot, task_id, reason, data in rows]

    def checkpoint(self, engine: sa.Engine) -> None:
        with engine.connect() as conn:
            conn.exec_driver_sql("PRAGMA wal_checkpoint(PASSIVE)")

    def leadership(self, job: str) -> Leadership:
        path = self.url.database or ""
        return _FileLeadership(f"{path}.{job}.lock" if path not in ("", ":memory:") else "")

    def missing(self, create: bool) -> str | None:
        """The file, or its directory, that is not there (SQLite would make the file on
        connecting, and say only that it cannot open a file in a missing directory)."""
        path = self.url.database or ""
        if path in ("", ":memory:"):
            return None if create else ("the database is in memory: it is new each time, "
                                        "and gone with the process")
        if path.startswith("file:"):  # a URI filename: SQLite reads it
            return None
        file = Path(path)
        folder = file.parent
        if file.is_dir():
            return f"'{path}' is a directory, not a database file"
        if not folder.exists():
            return f"the directory '{folder}' does not exist"
        if not folder.is_dir():
            return f"'{folder}' is not a directory"
        if not create and not file.exists():
            return (f"no database at '{path}': socm serve MODEL --db URL makes one "
                    f"(a mistyped --db?)")
        return None


class PostgreSQL(Dialect):
    """PostgreSQL through psycopg. Any question is a round trip and a write may wait
    on other processes' locks, so the calls run in a thread of their own and the hot
    path asks no more than it must."""

    backend = "postgresql"
    #: Key of the advisory lock that serializes fleet writes.
    LOCK_KEY = 0x50C3

    def __init__(self, url: sa.URL):
        if url.get_driver_name() not in ("psycopg", "psycopg2"):
            url = url.set(drivername="postgresql+psycopg")
        super().__init__(url)
        self._listener: _Listener | None = None

    def engines(self) -> tuple[sa.Engine, sa.Engine]:
        write = sa.create_engine(self.url, pool_pre_ping=True, pool_size=4, max_overflow=4)
        # reads are single statements: autocommit spares each a BEGIN and a ROLLBACK
        read = sa.create_engine(self.url, pool_pre_ping=True, pool_size=4, max_overflow=4,
                                isolation_level="AUTOCOMMIT")
        return write, read

    def runner(self) -> Runner:
        return OneThread()

    def lock(self, conn: sa.Connection) -> None:
        conn.execute(sa.text("SELECT pg_advisory_xact_lock(:key)"), {"key": self.LOCK_KEY})

    def insert(self, table: sa.Table) -> postgresql.Insert:
        return postgresql.insert(table)

    def newer_than(self, conn: sa.Connection, seq: int) -> bool:
        return True  # asking would be a round trip: the catch-up query itself asks

    def notified_newer(self, seq: int) -> bool:
        # every commit of every process notifies (the trigger of migration 0005): a read
        # asks the log only when one came, or while the listener is not listening
        if self._listener is None:
            self._listener = _Listener(self.url)
        return self._listener.newer_than(seq)

    def close(self) -> None:
        if self._listener is not None:
            self._listener.stop()
            self._listener = None

    def saw(self, seq: int) -> None:
        if self._listener is not None:
            self._listener.seq = max(self._listener.seq, seq)

    def request_task(self, conn: sa.Connection, key: str) -> str | None:
        return conn.execute(sa.select(db.requests.c.task)
                            .where(db.requests.c.key == key)).scalar()

    def checkpoint(self, engine: sa.Engine) -> None:
        """Nothing to do: the server checkpoints by itself."""

    def leadership(self, job: str) -> Leadership:
        return _AdvisoryLeadership(self.url, self.LOCK_KEY + 1 + zlib.crc32(job.encode()) % 997)


class _FileLeadership(Leadership):
    """An exclusive ``flock`` on a file beside the database: the processes on one host
    share a SQLite file, and the kernel drops the lock with the process."""

    def __init__(self, path: str):
        self.path, self._fd = path, -1

    def try_acquire(self) -> bool:
        if self._fd >= 0:
            return True
        if not self.path:  # a database in memory is this process's alone
            self._fd = 0
            return True
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        self._fd = fd
        return True

    def release(self) -> None:
        if self._fd > 0:
            os.close(self._fd)  # (closing drops the lock)
        self._fd = -1


class _AdvisoryLeadership(Leadership):
    """A session-level advisory lock on a connection of its own: it lasts while the
    connection does, and the server drops it when the process dies."""

    def __init__(self, url: sa.URL, key: int):
        self.url, self.key = url, key
        self._conn: Any = None

    def try_acquire(self) -> bool:
        if self._conn is not None:
            try:
                self._conn.execute("SELECT 1")
                return True
            except Exception:  # noqa: BLE001 (the connection is gone, and the lock with it)
                self._conn = None
        import psycopg

        conninfo = self.url.set(drivername="postgresql").render_as_string(hide_password=False)
        try:
            conn = psycopg.connect(conninfo, autocommit=True)
        except psycopg.Error:
            return False
        held = conn.execute("SELECT pg_try_advisory_lock(%s)", (self.key,)).fetchone()
        if held is None or not held[0]:
            conn.close()
            return False
        self._conn = conn
        return True

    def release(self) -> None:
        if self._conn is not None:
            with contextlib.suppress(Exception):
                self._conn.close()
        self._conn = None


class _Listener:
    """``LISTEN socm_events`` on a connection of its own, in a thread: the highest seq
    any process has notified since it listened. Until it listens (and whenever its
    connection is lost, until it listens again) it knows nothing, and every question is
    answered "ask"."""

    CHANNEL = "socm_events"

    def __init__(self, url: sa.URL):
        self.conninfo = url.set(drivername="postgresql").render_as_string(hide_password=False)
        self.seq = 0
        self.live = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="socm-listen")
        self._thread.start()

    def newer_than(self, seq: int) -> bool:
        return not self.live or self.seq > seq

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)

    def _run(self) -> None:
        import psycopg

        while not self._stop.is_set():
            try:
                # (a peer gone without a word: the ping below fails within seconds)
                with psycopg.connect(self.conninfo, autocommit=True, keepalives=1,
                                     keepalives_idle=5, keepalives_interval=2,
                                     keepalives_count=2, tcp_user_timeout=5000) as conn:
                    conn.execute(f"LISTEN {self.CHANNEL}")
                    # (what was committed before it listened: the log's end, now)
                    last = conn.execute("SELECT max(seq) FROM events").fetchone()
                    self.seq = max(self.seq, int(last[0] or 0) if last else 0)
                    self.live = True
                    while not self._stop.is_set():
                        for note in conn.notifies(timeout=0.5):
                            if note.payload.isdigit():
                                self.seq = max(self.seq, int(note.payload))
                        # (a connection gone half-open notifies nothing: a ping every
                        # half second, unanswered, fails it by tcp_user_timeout)
                        conn.execute("SELECT 1")
            except psycopg.Error:
                pass
            self.live = False
            self._stop.wait(1.0)


class _Row(NamedTuple):
    """An event's row, as SQLAlchemy's would be."""

    seq: int
    type: str
    time: float
    robot: str | None
    task: str | None
    reason: str
    data: dict[str, Any]


def _driver(conn: sa.Connection) -> Any:
    """The driver's own connection under ``conn``."""
    return conn.connection.driver_connection


def _sqlite_pragmas(engine: sa.Engine, writes: bool) -> None:
    @sa.event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, record: Any) -> None:
        dbapi_connection.isolation_level = None  # we say when transactions begin
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA synchronous=NORMAL")
        cursor.execute("PRAGMA busy_timeout=30000")
        if writes:
            cursor.execute("PRAGMA wal_autocheckpoint=0")
        cursor.close()
