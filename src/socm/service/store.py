"""The fleet in a database: commands committed as events, read back by every process.

Each service process holds a :class:`~socm.fleet.Fleet` in memory and the
database holds its event log. Before every request a process applies the
events other processes committed since it last looked (``seq`` above its
own). A write runs under one lock for the whole database, held to its
commit: ``BEGIN IMMEDIATE`` on SQLite, a transaction-level advisory lock
(``pg_advisory_xact_lock``) on PostgreSQL. So writes are serial across all
processes, each decides on the fleet as every earlier write left it, and no
robot is ever dispatched to two open tasks nor a task twice. Events get their
``seq`` in commit order, so a reader that resumes after the last ``seq`` it
saw misses nothing.

A response is sent only after its events are committed. If a command fails
after it changed the fleet in memory (a database error at commit), the
process rebuilds the fleet from the log before anything else reads it.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import functools
import hashlib
import threading
import time
from collections.abc import Callable
from typing import TypeVar

import sqlalchemy as sa
from sqlalchemy.dialects.postgresql import insert as postgresql_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert

from ..core.errors import InputError
from ..fleet import Event, EventType, Fleet, TaskState
from ..io.modelfile import read_model_bytes
from . import db
from .auth import Principal, hash_token, match, new_token
from .migrations import upgrade
from .schemas import event_out, robot_out

__all__ = ["FleetStore", "Unavailable"]

T = TypeVar("T")
#: Key of the advisory lock that serializes fleet writes on PostgreSQL.
_PG_LOCK = 0x50C3
#: Ended tasks a process holds in memory, the latest ended; older ones are read back
#: from their events when asked for by id (lists show the open and these).
KEEP_FINISHED = 1_000


class Unavailable(InputError):
    """The database did not answer (HTTP 503); nothing was acknowledged."""

    default_code = "unavailable"


class FleetStore:
    """A fleet whose every change is committed to ``url`` before it is acknowledged."""

    def __init__(self, url: str, heartbeat_timeout: float = 30.0,
                 clock: Callable[[], float] = time.time):
        self.url = url
        self.heartbeat_timeout = heartbeat_timeout
        self.clock = clock
        self.write_engine, self.read_engine = db.connect(url)
        self.postgres = self.write_engine.dialect.name == "postgresql"
        self.fleet: Fleet | None = None
        self.model_id: int | None = None
        self._mutex = threading.RLock()
        self._tokens: dict[str, Principal] = {}
        self._beats: dict[str, float] = {}  # heartbeats not yet written (flush_heartbeats)
        self.committed = 0  # writes with events this process committed (the streams watch)
        # SQLite's calls take tens of microseconds to a millisecond and never wait on a
        # network, so they run on the event loop: handed to a thread, they cost more than
        # they take (the threads contend for the GIL, and a handoff can wait out its 5 ms
        # switch interval: p99 27 ms at 200 tasks/s, against 5 ms inline). PostgreSQL's
        # wait on round trips and on other processes' locks: one thread does them (the
        # work is serial under the mutex anyway).
        self._thread = (concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="socm-store")
                        if self.postgres else None)

    # -- opening ---------------------------------------------------------------------------
    def open(self, model_bytes: bytes | None = None, label: str = "") -> str | None:
        """Migrate the database, seed it on first use with the model file ``model_bytes``
        (its robots join ``offline`` until they report), and load the fleet. Returns a
        new admin token when the database had none (to be shown once), else ``None``."""
        with self._guard(), self._transaction() as conn:
            upgrade(conn)
            if conn.execute(sa.select(sa.func.count()).select_from(db.models)).scalar() == 0:
                if model_bytes is None:
                    raise InputError("a new database needs a model file to serve",
                                     ("MODEL",), code="missing_field")
                self._seed(conn, model_bytes, label)
            token = None
            if conn.execute(sa.select(sa.func.count()).select_from(db.tokens)).scalar() == 0:
                token = self._insert_token(conn, "admin", None, "admin")
        self._rebuild(grace=True)
        return token

    def _seed(self, conn: sa.Connection, data: bytes, label: str) -> None:
        model = read_model_bytes(data, label or "the model")
        model_id = self._insert_model(conn, data, label)
        now = self.clock()
        fleet = Fleet(model, self.heartbeat_timeout)
        new = fleet.switch_model(model, now, label or "initial model", model_id=model_id)
        for robot in model.scenario_.robots:
            new += fleet.register_robot(robot.name, robot.capabilities, now, status="offline")
        self._append(conn, new)

    def _insert_model(self, conn: sa.Connection, data: bytes, label: str) -> int:
        return conn.execute(db.models.insert().values(
            created=self.clock(), sha256=hashlib.sha256(data).hexdigest(), label=label,
            data=data).returning(db.models.c.id)).scalar_one()

    def model_sha256(self) -> str:
        """The SHA-256 of the model file served now."""
        with self._guard(mutex=False), self.read_engine.connect() as conn:
            return conn.execute(sa.select(db.models.c.sha256).where(
                db.models.c.id == self.model_id)).scalar_one()

    async def run(self, method: Callable[..., T], *args, **kwargs) -> T:
        """``method(*args, **kwargs)`` for async code: at once on SQLite, in the store's
        thread on PostgreSQL."""
        if self._thread is None:
            return method(*args, **kwargs)
        call = functools.partial(method, *args, **kwargs)
        return await asyncio.get_running_loop().run_in_executor(self._thread, call)

    def close(self) -> None:
        if self._thread is not None:
            self._thread.shutdown(wait=True)
        if self.fleet is not None:
            self.flush_heartbeats()
        self.write_engine.dispose()
        self.read_engine.dispose()

    # -- reading and writing ---------------------------------------------------------------
    def read(self, view: Callable[[Fleet, float], T]) -> T:
        """``view(fleet, now)`` on the fleet as the database has it now."""
        with self._guard():
            with self.read_engine.connect() as conn:
                self._catch_up(conn)
            return view(self.fleet, self.clock())

    def write(self, command: Callable[[Fleet, float], tuple[T, list[Event]]],
              beat: str | None = None) -> T:
        """Run ``command(fleet, now)`` -> ``(result, events)`` under the database's write
        lock and commit its events (and ``beat``'s heartbeat) before returning."""
        with self._guard():
            applied = self.fleet.applied
            try:
                with self._transaction() as conn:
                    self._catch_up(conn)
                    applied = self.fleet.applied
                    now = self.clock()
                    result, new = command(self.fleet, now)
                    self._append(conn, new)
                    if beat is not None and beat in self.fleet.robots:
                        self._upsert_beats(conn, {beat: self.fleet.robots[beat].last_report})
                if new:
                    self.committed += 1  # this process's followers look at once
                return result
            except BaseException:
                if self.fleet.applied != applied:  # changed in memory, not committed
                    self._rebuild()
                raise

    def report(self, name: str, **state) -> dict:
        """A robot's report (:meth:`Fleet.report`), answered with the robot. One that
        changes nothing is a bare heartbeat: kept in memory and written with the
        others by :meth:`flush_heartbeats` (the sweeper does, every period), so a
        fleet's once-a-second reports do not each take the database's write lock.
        One that changes anything is committed, events and heartbeat, before the
        answer."""
        with self._guard():
            with self.read_engine.connect() as conn:
                self._catch_up(conn)
            fleet = self.fleet
            if not fleet.report_changes(name, **state):
                now = self.clock()
                robot = fleet.robots[name]
                robot.last_report = self._beats[name] = max(robot.last_report, now)
                return robot_out(robot, now, fleet.heartbeat_timeout)

            def command(fleet: Fleet, now: float):
                events = fleet.report(name, now, **state)
                return robot_out(fleet.robot(name), now, fleet.heartbeat_timeout), events

            return self.write(command, beat=name)

    def flush_heartbeats(self) -> None:
        """Write the heartbeats :meth:`report` kept in memory."""
        with self._guard():
            if not self._beats:
                return
            beats, self._beats = self._beats, {}
            try:
                with self._transaction() as conn:
                    self._upsert_beats(conn, beats)
            except BaseException:
                for robot, at in beats.items():  # kept for the next flush
                    self._beats[robot] = max(at, self._beats.get(robot, at))
                raise

    def sweep(self) -> list[Event]:
        """Robots silent too long go offline, due tasks go out: :meth:`Fleet.sweep`,
        after reading every robot's last heartbeat (another process may have had it)."""
        def command(fleet: Fleet, now: float):
            events = fleet.sweep(now)
            return events, events

        with self._guard():
            self.flush_heartbeats()
            with self.read_engine.connect() as conn:
                self._refresh_heartbeats(conn)
            return self.write(command)

    def checkpoint(self) -> None:
        """SQLite: copy the write-ahead log into the database. Under the fleet's lock, so
        no commit lands between the copy and the next write, which then starts the log
        over: at hundreds of commits a second a checkpoint beside the writes never
        catches up, and the log (and every read, which searches it) grows without end.
        The bulk is copied first, beside the writes; the lock is held only to copy the
        few pages committed meanwhile."""
        with self._guard(mutex=False):
            db.checkpoint(self.read_engine)
        with self._guard():
            db.checkpoint(self.read_engine)

    def events_after(self, seq: int, limit: int = 500, task: str | None = None) -> list[dict]:
        """Stored events with ``seq`` above ``seq`` (of one ``task``), oldest first (no
        lock: commits are serial, so a later read never finds an earlier ``seq``)."""
        query = sa.select(db.events).where(db.events.c.seq > seq)
        if task is not None:
            query = query.where(db.events.c.task == task)
        query = query.order_by(db.events.c.seq).limit(limit)
        with self._guard(mutex=False), self.read_engine.connect() as conn:
            return [event_out(_event(row)) for row in conn.execute(query)]

    # -- models and tokens -----------------------------------------------------------------
    def switch_model(self, data: bytes, label: str, model=None) -> dict:
        """Store the model file ``data`` and allocate with it from now on; ``model`` is
        ``data`` read and validated (:func:`~socm.io.modelfile.read_model_bytes`), read
        here when not given."""
        if model is None:
            model = read_model_bytes(data, label or "the uploaded model")

        def command(fleet: Fleet, now: float):
            # the row is written in this transaction: no event names a model not stored
            model_id = self._insert_model(self._conn, data, label)
            events = fleet.switch_model(model, now, label or "model uploaded", model_id)
            self.model_id = model_id
            return {"model_id": model_id}, events

        return self.write(command)

    def known_principal(self, token: str | None) -> Principal | None:
        """Who holds ``token``, among the tokens already read (``None``: look further)."""
        return match(token, self._tokens) if token else None

    def principal(self, token: str | None) -> Principal:
        """Who holds ``token``; unknown tokens are looked up once more in the database
        (``socm token create`` may have just made one)."""
        if not token:
            raise InputError("a bearer token is needed (Authorization: Bearer TOKEN)",
                             ("authorization",), code="unauthorized")
        found = match(token, self._tokens)
        if found is None:
            with self._guard(mutex=False), self.read_engine.connect() as conn:
                self._tokens = {row.hash: Principal(row.role, row.name, row.robot)
                                for row in conn.execute(sa.select(db.tokens))}
            found = match(token, self._tokens)
        if found is None:
            raise InputError("the token is not known to this service", ("authorization",),
                             code="unauthorized")
        return found

    def create_token(self, role: str, robot: str | None = None, name: str = "") -> str:
        with self._guard(), self._transaction() as conn:
            upgrade(conn)
            return self._insert_token(conn, role, robot, name or (robot or role))

    def _insert_token(self, conn, role: str, robot: str | None, name: str) -> str:
        token = new_token()
        conn.execute(db.tokens.insert().values(hash=hash_token(token), role=role, robot=robot,
                                               name=name, created=self.clock()))
        return token

    # -- inside ----------------------------------------------------------------------------
    def _guard(self, mutex: bool = True):
        return _Guard(self._mutex if mutex else None)

    def _transaction(self):
        return _Transaction(self)

    def _catch_up(self, conn: sa.Connection) -> None:
        if not self._others_wrote(conn):
            return
        rows = conn.execute(sa.select(db.events).where(db.events.c.seq > self.fleet.seq)
                            .order_by(db.events.c.seq)).all()
        for row in rows:
            event = _event(row)
            model_id = event.data.get("model_id") if event.type == "model_changed" else None
            if model_id is not None and model_id != self.model_id:
                self.fleet.use_model(self._load_model(conn, model_id))
                self.model_id = model_id
            self.fleet.apply(event)

    def _others_wrote(self, conn: sa.Connection) -> bool:
        """Has another connection committed events this fleet has not applied? Commits
        are serial, so the log's last ``seq`` says. On SQLite it is asked through the
        driver (microseconds; this runs before every request, where SQLAlchemy's
        execution machinery would cost a tenth of a millisecond); on PostgreSQL, where
        any question is a round trip, the catch-up query itself is asked."""
        if self.postgres:
            return True
        cursor = conn.connection.driver_connection.execute("SELECT max(seq) FROM events")
        last = cursor.fetchone()[0]
        return last is not None and last > self.fleet.seq

    def _rebuild(self, grace: bool = False) -> None:
        """The fleet from the whole log (on opening, and after a failed write). With
        ``grace``, every robot not offline has a full heartbeat timeout to report again."""
        with self.read_engine.connect() as conn:
            last = conn.execute(sa.select(db.events.c.data).where(
                db.events.c.type == "model_changed").order_by(db.events.c.seq.desc())
                .limit(1)).scalar_one()
            self.model_id = last["model_id"]
            self.fleet = Fleet(self._load_model(conn, self.model_id), self.heartbeat_timeout,
                               keep_finished=KEEP_FINISHED, load_task=self._stored_task,
                               find_request=self._stored_request)
            for row in conn.execute(sa.select(db.events).order_by(db.events.c.seq)):
                self.fleet.apply(_event(row))
            self._refresh_heartbeats(conn)
        for name, at in self._beats.items():  # heartbeats not yet written
            if name in self.fleet.robots:
                self.fleet.robots[name].last_report = max(self.fleet.robots[name].last_report, at)
        if grace:
            now = self.clock()
            for robot in self.fleet.robots.values():
                if robot.status != "offline":
                    robot.last_report = max(robot.last_report, now)

    def _stored_task(self, task_id: str) -> TaskState:
        """A task the fleet no longer holds, from its events (by the index on ``task``)."""
        with self.read_engine.connect() as conn:
            rows = conn.execute(sa.select(db.events).where(db.events.c.task == task_id)
                                .order_by(db.events.c.seq)).all()
        return TaskState.replayed([_event(row) for row in rows])

    def _stored_request(self, request_id: str) -> str | None:
        """The task a ``request_id`` made, for a task the fleet no longer holds. A
        submit asks, in its write transaction: the table is current (on SQLite,
        through the driver, as in :meth:`_others_wrote`)."""
        key, conn = db.request_key(request_id), self._conn
        if self.postgres:
            return conn.execute(sa.select(db.requests.c.task)
                                .where(db.requests.c.key == key)).scalar()
        row = conn.connection.driver_connection.execute(
            "SELECT task FROM requests WHERE key = ?", (key,)).fetchone()
        return None if row is None else row[0]

    def _refresh_heartbeats(self, conn: sa.Connection) -> None:
        robots = self.fleet.robots
        for name, last in conn.execute(sa.select(db.heartbeats)):
            if name in robots:
                robots[name].last_report = max(robots[name].last_report, last)

    def _load_model(self, conn: sa.Connection, model_id: int):
        data = conn.execute(sa.select(db.models.c.data).where(db.models.c.id == model_id)
                            ).scalar_one()
        return read_model_bytes(data, f"stored model {model_id}")

    def _append(self, conn: sa.Connection, new: list[Event]) -> None:
        """Insert ``new`` with the next ``seq`` numbers. The caller holds the write lock
        and has caught up, so the log ends at the fleet's ``seq``: numbering here (not
        by the database's sequence, which may skip after a rollback) keeps ``seq``
        gap-free and spares a RETURNING round trip."""
        if not new:
            return
        if self.fleet is not None:
            last = self.fleet.seq
        else:  # a new database being seeded
            last = conn.execute(sa.select(sa.func.max(db.events.c.seq))).scalar() or 0
        rows = [{"seq": last + i, "type": e.type, "time": e.time, "robot": e.robot,
                 "task": e.task, "reason": e.reason, "data": e.data}
                for i, e in enumerate(new, 1)]
        conn.execute(db.events.insert(), rows)
        asked = [{"key": db.request_key(e.data["request_id"]), "task": e.task} for e in new
                 if e.type == "task_submitted" and e.data.get("request_id") is not None]
        if asked:
            conn.execute(db.requests.insert(), asked)
        if self.fleet is not None:
            self.fleet.seq = last + len(new)

    def _upsert_beats(self, conn: sa.Connection, beats: dict[str, float]) -> None:
        """Write heartbeats, a row per robot, in one statement (an upsert on both
        databases)."""
        insert = (postgresql_insert if self.postgres else sqlite_insert)(db.heartbeats)
        statement = insert.on_conflict_do_update(
            index_elements=[db.heartbeats.c.robot],
            set_={"last_report": insert.excluded.last_report})
        conn.execute(statement, [{"robot": r, "last_report": t} for r, t in beats.items()])


class _Guard:
    """The process's fleet mutex (when given), and database errors as :class:`Unavailable`."""

    def __init__(self, mutex):
        self.mutex = mutex

    def __enter__(self):
        if self.mutex is not None:
            self.mutex.acquire()
        return self

    def __exit__(self, kind, exc, tb):
        if self.mutex is not None:
            self.mutex.release()
        if isinstance(exc, sa.exc.DBAPIError | sa.exc.TimeoutError):
            raise Unavailable(f"the database did not answer "
                              f"({type(exc.orig if hasattr(exc, 'orig') else exc).__name__}); "
                              "nothing was changed; retry") from None
        return False


class _Transaction:
    """A write transaction holding the database-wide write lock to its commit."""

    def __init__(self, store: FleetStore):
        self.store = store

    def __enter__(self) -> sa.Connection:
        self._context = self.store.write_engine.begin()
        conn = self._context.__enter__()
        if self.store.postgres:
            conn.execute(sa.text("SELECT pg_advisory_xact_lock(:key)"), {"key": _PG_LOCK})
        self.store._conn = conn
        return conn

    def __exit__(self, kind, exc, tb):
        self.store._conn = None
        return self._context.__exit__(kind, exc, tb)


def _event(row) -> Event:
    return Event(EventType(row.type), row.time, row.robot, row.task, row.reason, dict(row.data),
                 row.seq)
