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

:class:`FleetStore` composes the parts, a module each: :mod:`.events` (the
log), :mod:`.snapshots` (the fleet's state every so often, so start-up replays
only the tail; and compaction), :mod:`.models` (model files), :mod:`.tokens`,
:mod:`.telemetry` (heartbeats), :mod:`.locking` (the locks) and :mod:`.dialect`
(what differs between SQLite and PostgreSQL, chosen once from the URL).
"""

from __future__ import annotations

import contextlib
import functools
import logging
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any, TypeVar

import sqlalchemy as sa

from ...core.allocation import Allocator
from ...core.errors import InputError
from ...core.names import clean_name, unknown
from ...fleet import Event, EventType, Fleet, FleetError, TaskState
from ...fleet.snapshot import restore, take
from ...io.modelfile import read_model_bytes
from .. import db
from ..auth import Principal
from ..migrations import upgrade
from ..schemas import event_out, robot_out
from . import models
from .dialect import dialect_for, outcome_of, unwrap
from .events import EventLog
from .locking import Guard, Unavailable, WriteLock
from .snapshots import SNAPSHOT_EVENTS, SNAPSHOT_SECONDS, Snapshots
from .telemetry import Heartbeats
from .tokens import MAX_LIFETIME, Tokens

__all__ = ["FleetStore", "SteadyClock", "Unavailable"]

T = TypeVar("T")
#: Ended tasks a process holds in memory, the latest ended; older ones are read back
#: from their events when asked for by id (lists show the open and these).
KEEP_FINISHED = 1_000
_NOT_OPEN = "the store is not open (FleetStore.open loads the fleet)"


class FleetStore:
    """A fleet whose every change is committed to ``url`` before it is acknowledged."""

    def __init__(self, url: str, heartbeat_timeout: float = 30.0,
                 clock: Callable[[], float] | None = None, *, speed: float = 1.0):
        self.url = url
        self.heartbeat_timeout = heartbeat_timeout
        self.speed = speed
        # (silences are measured on it: a steady clock unless a test gives its own)
        self.clock: Callable[[], float] = clock if clock is not None else SteadyClock()
        self.dialect = dialect_for(url)
        self.write_engine, self.read_engine = self.dialect.engines()
        self._fleet: Fleet | None = None  # loaded by open
        self._reading_back = False  # (after a failed write, in a thread: _read_back_apart)
        self._closing = threading.Event()
        self.model_id: int | None = None  # of the model the fleet allocates with
        self._on_commit: dict[int, Callable[[list[dict]], None]] = {}  # by id: who is told
        self.log = EventLog(self.dialect)
        # (expiry is the wall clock's: a date, whatever the clock did since the start)
        self.tokens = Tokens(clock if clock is not None else time.time)
        self.heartbeats = Heartbeats(self.dialect)
        self.snapshots = Snapshots()
        self._lock = WriteLock(self.write_engine, self.dialect)
        mutex = threading.RLock()
        self._exclusive = Guard(mutex)  # one fleet operation at a time in this process
        self._concurrent = Guard()  # beside them: reads of what the fleet does not hold
        self._runner = self.dialect.runner()

    @property
    def fleet(self) -> Fleet:
        """The fleet in memory, as this process last read or changed it."""
        if self._fleet is None:
            if self._reading_back:
                raise Unavailable("the fleet is being read back from the database after a "
                                  "write the database refused; nothing was changed; retry")
            raise RuntimeError(_NOT_OPEN)
        return self._fleet

    # -- opening ---------------------------------------------------------------------------
    def open(self, model_bytes: bytes | None = None, label: str = "") -> str | None:
        """Migrate the database, seed it on first use with the model file ``model_bytes``
        (its robots join ``offline`` until they report), and load the fleet. Returns a
        new admin token when the database had none (to be shown once), else ``None``."""
        with self._exclusive, self._lock.transaction() as conn:
            upgrade(conn)
            # a write that changes nothing: a database that cannot be written is refused
            # now, not at the first request
            conn.execute(sa.text("UPDATE alembic_version SET version_num = version_num"))
            if _empty(conn, db.models):
                if model_bytes is None:
                    raise InputError("a new database needs a model file to serve",
                                     ("MODEL",), code="missing_field")
                self._seed(conn, model_bytes, label)
            token = None
            if _empty(conn, db.tokens):
                token = self.tokens.insert(conn, "admin", None, "admin", self.tokens.clock())
        self._rebuild(grace=True)
        return token

    def _seed(self, conn: sa.Connection, data: bytes, label: str) -> None:
        model = read_model_bytes(data, label or "the model")
        now = self.clock()
        model_id = models.insert(conn, data, label, now)
        fleet = Fleet(model, self.heartbeat_timeout)
        new = fleet.switch_model(model, now, label or "initial model", model_id=model_id)
        for robot in model.scenario_.robots:
            new += fleet.register_robot(robot.name, robot.capabilities, now, status="offline",
                                        vda=robot.vda.model_dump() if robot.vda else None)
        self.log.append(conn, new, self.log.last_seq(conn))

    def model_sha256(self) -> str:
        """The SHA-256 of the model file served now."""
        if self.model_id is None:
            raise RuntimeError(_NOT_OPEN)
        with self._reading() as conn:
            return models.sha256(conn, self.model_id)

    async def run(self, method: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        """``method(*args, **kwargs)`` for async code, where the dialect runs the store's
        calls (at once on SQLite, in the store's thread on PostgreSQL)."""
        return await self._runner(method, *args, **kwargs)

    def close(self) -> None:
        self._closing.set()
        self._runner.close()
        try:
            if self._fleet is not None or self._reading_back:
                self.flush_heartbeats()
            self.flush_token_uses()
        except InputError as exc:  # the database gone: what was pending cannot be kept
            logging.getLogger("socm.service").warning("closing: %s", exc)
        self.dialect.close()
        self.write_engine.dispose()
        self.read_engine.dispose()

    # -- reading and writing ---------------------------------------------------------------
    def read(self, view: Callable[[Fleet, float], T]) -> T:
        """``view(fleet, now)`` on the fleet as the database has it now."""
        with self._exclusive:
            self._refresh()
            return view(self.fleet, self.clock())

    def write(self, command: Callable[[Fleet, float], tuple[T, list[Event]]],
              beat: str | None = None) -> T:
        """Run ``command(fleet, now)`` -> ``(result, events)`` under the database's write
        lock and commit its events (and ``beat``'s heartbeat) before returning."""
        outcome: T = unwrap(self.write_many([(command, beat)])[0])
        return outcome

    async def commit(self, command: Callable[[Fleet, float], tuple[T, list[Event]]],
                     beat: str | None = None) -> T:
        """:meth:`write` for async code: on PostgreSQL, writes that wait their turn
        meanwhile are committed with it in one transaction (:meth:`write_many`)."""
        outcome: T = await self._runner.batched(self.write_many, (command, beat))
        return outcome

    def write_many(self, writes: list[tuple[Callable[[Fleet, float], tuple[Any, list[Event]]],
                                            str | None]]) -> list[Any]:
        """Run each ``(command, beat)`` of ``writes`` as :meth:`write` does, in order, in
        one transaction and one commit: a group commit (one round of the database-wide
        lock and its round trips for all). Returns each one's result, or the exception
        it raised: a command that raises without changing the fleet is refused alone,
        and the others go on. If one raises after changing the fleet, nothing is
        committed, the fleet is rebuilt, and each is run again on its own; if the
        commit fails, every one fails with its error."""
        with self._exclusive:
            fleet = self.fleet
            applied = fleet.applied
            outcomes: list[Any] = []
            try:
                with self._lock.transaction() as conn:
                    self._catch_up(conn)
                    applied = fleet.applied
                    new: list[Event] = []
                    beats: dict[str, Any] = {}
                    for command, beat in writes:
                        before = fleet.applied
                        try:
                            result, events = command(fleet, self.clock())
                        except Exception as exc:
                            if fleet.applied != before or len(writes) == 1 \
                                    or _database_failed(exc):  # (its transaction too)
                                raise
                            outcomes.append(exc)  # refused, and nothing changed
                            continue
                        outcomes.append(result)
                        new += events
                        if beat is not None and beat in fleet.robots:
                            beats[beat] = self.heartbeats.of(fleet.robots[beat])
                    fleet.seq = self.log.append(conn, new, fleet.seq)
                    if beats:
                        self.heartbeats.write(conn, beats)
                if beats:
                    self.heartbeats.written(beats)
            except BaseException as exc:
                changed = fleet.applied != applied
                if changed and _database_failed(exc):  # (a full disk, a lost server, ...)
                    self._read_back_apart()
                    raise
                if changed:  # changed in memory, not committed
                    try:
                        self._rebuild()
                    except Exception:  # (the database gone too): apart, then
                        self._read_back_apart()
                        raise
                if changed and len(writes) > 1 and isinstance(exc, Exception):
                    return [outcome_of(functools.partial(self.write, *one)) for one in writes]
                raise
            if new and self._on_commit:  # committed: its followers have it at once
                first = fleet.seq - len(new) + 1  # (one whose loop ended is not told)
                told = [event_out(replace(e, seq=first + i)) for i, e in enumerate(new)]
                for tell in list(self._on_commit.values()):
                    with contextlib.suppress(RuntimeError):
                        tell(told)
            return outcomes

    def report(self, name: str, **state: Any) -> dict:
        """A robot's report (:meth:`Fleet.report`), answered with the robot. One that
        changes nothing an event records is a heartbeat (its battery and location
        current state): kept in memory and written with the others by
        :meth:`flush_heartbeats` (the sweeper does, every period), so a fleet's
        once-a-second reports do not each take the database's write lock. One that
        changes more is committed, events and heartbeat, before the answer."""
        beat = self._heartbeat(name, state)
        return beat if beat is not None else self.write(_reported(name, state), beat=name)

    async def report_async(self, name: str, **state: Any) -> dict:
        """:meth:`report` for async code (its write committed as :meth:`commit`'s)."""
        beat = await self.run(self._heartbeat, name, state)
        if beat is not None:
            return beat
        answer: dict = await self.commit(_reported(name, state), beat=name)
        return answer

    def _heartbeat(self, name: str, state: dict[str, Any]) -> dict | None:
        """The robot's report kept as a heartbeat, answered with the robot, when it
        changes nothing an event records; else ``None`` (to be committed)."""
        with self._exclusive:
            self._refresh()
            fleet = self.fleet
            if fleet.report_changes(name, **state):
                return None
            now = self.clock()
            robot = fleet.robots[name]
            fleet.telemetry(name, battery=state.get("battery"),
                            location=state.get("location"))
            self.heartbeats.beat(name, robot, now)
            return robot_out(robot, now, fleet.heartbeat_timeout)

    def committed_seq(self) -> int:
        """The last ``seq`` this process knows to be committed (taken under the fleet's
        lock: no write of this process is between its insert and its commit)."""
        with self._exclusive:
            return self.fleet.seq

    def on_commit(self, tell: Callable[[list[dict]], None]) -> Callable[[], None]:
        """Call ``tell(events)`` after each commit of this process that has events (in
        the committing thread), with those events as :meth:`events_after` would read
        them (to be read, not changed); returns what stops it."""
        key = id(tell)
        self._on_commit[key] = tell

        def stop() -> None:
            self._on_commit.pop(key, None)
        return stop

    def flush_heartbeats(self) -> None:
        """Write the heartbeats :meth:`report` kept in memory."""
        with self._exclusive:
            self.heartbeats.flush(self._lock.transaction)

    def flush_token_uses(self) -> None:
        """Write when tokens were last used, as :meth:`Tokens.known` kept it in memory (at
        most once a minute per token)."""
        with self._exclusive:
            self.tokens.flush(self._lock.transaction)

    def keep_snapshot(self) -> None:
        """A snapshot, when one is due (:meth:`snapshot_due`): the sweeper asks."""
        if self.snapshot_due():
            self.save_snapshot()

    def sweep(self) -> list[Event]:
        """Robots silent too long go offline, due tasks go out: :meth:`Fleet.sweep`,
        after reading every robot's last heartbeat (another process may have had it).
        The heartbeats and tokens' last uses kept in memory are written first."""
        def command(fleet: Fleet, now: float) -> tuple[list[Event], list[Event]]:
            events = fleet.sweep(now)
            return events, events

        with self._exclusive:
            self.flush_heartbeats()
            self.flush_token_uses()
            with self.read_engine.connect() as conn:
                self.heartbeats.refresh(conn, self.fleet.robots, self.clock())
            return self.write(command)

    def save_transport(self, name: str, data: dict[str, Any]) -> None:
        """What the transport ``name``'s leading process sees, for every process."""
        with self._exclusive, self._lock.transaction() as conn:  # (a write as any other)
            conn.execute(self.dialect.upsert(db.transports, ["updated", "data"]),
                         {"name": name, "updated": self.clock(), "data": data})

    def transport(self, name: str) -> tuple[float, dict[str, Any]] | None:
        """When the transport ``name`` last said what it sees, and what; ``None`` if never."""
        with self._reading() as conn:
            row = conn.execute(sa.select(db.transports.c.updated, db.transports.c.data)
                               .where(db.transports.c.name == name)).first()
        return None if row is None else (float(row.updated), dict(row.data))

    def checkpoint(self) -> None:
        """Copy the database's write-ahead log into its files (SQLite's; PostgreSQL
        does its own). Under the fleet's lock, so no commit lands between the copy and
        the next write, which then starts the log over: at hundreds of commits a second
        a checkpoint beside the writes never catches up, and the log (and every read,
        which searches it) grows without end. The bulk is copied first, beside the
        writes; the lock is held only to copy the few pages committed meanwhile."""
        with self._concurrent:
            self.dialect.checkpoint(self.read_engine)
        with self._exclusive:
            self.dialect.checkpoint(self.read_engine)

    # -- snapshots and compaction ----------------------------------------------------------
    def snapshot_due(self) -> bool:
        """Have :data:`SNAPSHOT_EVENTS` events passed since the latest snapshot, or any in
        :data:`SNAPSHOT_SECONDS`? (No I/O: the sweeper asks every period.)"""
        behind = self.fleet.seq - self.snapshots.seq
        return behind >= SNAPSHOT_EVENTS or (
            behind > 0 and self.clock() - self.snapshots.at >= SNAPSHOT_SECONDS)

    def save_snapshot(self) -> int:
        """Write the fleet's state as a snapshot (:mod:`socm.fleet.snapshot`); returns
        the ``seq`` it stands for. Taken under the fleet's lock (a copy in memory),
        encoded beside the requests, written in a moment of the write lock."""
        with self._exclusive:
            data = take(self.fleet)
            data["model_id"] = self.model_id
        text = self.snapshots.encode(data)
        with self._exclusive, self._lock.transaction() as conn:
            self.snapshots.insert(conn, data["seq"], self.clock(), text)
        return int(data["seq"])

    def compact(self, keep: float) -> dict[str, int]:
        """Delete the events older than ``keep`` seconds that the latest snapshot stands
        for (never one after it, nor the one it names), and the older snapshots; a
        snapshot is written first when the log has grown since the latest. Returns
        how many events and snapshots went. The tasks whose events went are no longer
        found once they leave memory."""
        if not keep >= 0:
            raise InputError(f"keep must be a duration >= 0, got {keep!r}", ("keep",),
                             code="out_of_range")
        if self.fleet.seq > self.snapshots.seq:
            self.save_snapshot()
        with self._exclusive, self._lock.transaction() as conn:
            return self.snapshots.compact(conn, self.clock() - keep)

    def events_after(self, seq: int, limit: int = 500, task: str | None = None) -> list[dict]:
        """Stored events with ``seq`` above ``seq`` (of one ``task``), oldest first (no
        lock: commits are serial, so a later read never finds an earlier ``seq``)."""
        with self._reading() as conn:
            events = [event_out(e) for e in self.log.read(conn, seq, task, limit)]
        if events:  # (committed: a read of this process must see them too)
            self.dialect.saw(events[-1]["seq"])
        return events

    # -- models and tokens -----------------------------------------------------------------
    def switch_model(self, data: bytes, label: str, model: Allocator | None = None,
                     on_conflict: str = "refuse") -> dict:
        """Store the model file ``data`` and allocate with it from now on; ``model`` is
        ``data`` read and validated (:func:`~socm.io.modelfile.read_model_bytes`), read
        here when not given. ``on_conflict``: :meth:`Fleet.switch_model`'s."""
        if model is None:
            model = read_model_bytes(data, label or "the uploaded model")

        def command(fleet: Fleet, now: float) -> tuple[dict, list[Event]]:
            # the row is written in this transaction: no event names a model not stored
            model_id = models.insert(self._lock.conn, data, label, now)
            events = fleet.switch_model(model, now, label or "model uploaded", model_id,
                                        on_conflict)
            self.model_id = model_id
            return {"model_id": model_id}, events

        return self.write(command)

    def known_principal(self, token: str | None) -> Principal | None:
        """Who holds ``token``, among the tokens read in the last half second (``None``:
        look further, with :meth:`principal`); no I/O, every request asks."""
        return self.tokens.known(token)

    def principal(self, token: str | None) -> Principal:
        """Who holds ``token``, reading the tokens again when this process's copy is
        older than half a second or does not know it (``socm token create`` may have
        just made one); a revoked or expired token is refused."""
        return self.tokens.principal(token, self._reading)

    def check_database(self, create: bool = False) -> None:
        """Refuse (at ``db``) a database that is not there: a missing file or
        directory, or (unless it is to be ``create``-d) one that holds no fleet's tables.
        Nothing is created or written."""
        missing = self.dialect.missing(create)
        if missing is not None:
            raise InputError(missing, ("db",), code="file_not_found")
        if create:
            return
        try:
            with self.read_engine.connect() as conn:
                tables = set(sa.inspect(conn).get_table_names())
        except sa.exc.DBAPIError as exc:
            reason = str(getattr(exc, "orig", exc)).strip().splitlines() or [type(exc).__name__]
            raise InputError(f"cannot open the database: {reason[0]}", ("db",),
                             code="unreachable") from None
        if not {"events", "tokens"} <= tables:
            raise InputError("the database holds no socm fleet: socm serve MODEL --db URL "
                             "makes one (a mistyped --db?)", ("db",), code="not_found")

    def create_token(self, role: str, robot: str | None = None, name: str = "",
                     expires: float | None = None) -> str:
        """A new token of ``role`` held by ``name`` (default: the robot, or the role),
        for ``robot`` (a robot token: a robot of the fleet, by the name rule), usable for
        ``expires`` seconds (``None``: until revoked). Migrates the database first."""
        if (robot is None) == (role == "robot"):
            raise InputError("a robot token names its robot, and only a robot token does",
                             ("robot",), code="invalid_input")
        holder = clean_name(name, "a token's holder", ("name",)) if name else ""
        if robot is not None:
            robot = clean_name(robot, "a robot name", ("robot",))
        if expires is not None and not 0 < expires <= MAX_LIFETIME:
            raise InputError(f"a token's lifetime must be in (0, {MAX_LIFETIME:g}] seconds, "
                             f"got {expires!r}", ("expires",), code="out_of_range")
        if robot is not None:
            self._require_robot(robot)  # (before anything is written)
        self.migrate()
        with self._exclusive, self._lock.transaction() as conn:
            now = self.tokens.clock()
            return self.tokens.insert(conn, role, robot, holder or robot or role, now,
                                      None if expires is None else now + expires)

    def list_tokens(self) -> list[dict[str, Any]]:
        """Every token, oldest first: holder, role, robot, prefix, times and state; never
        a token nor its hash (:meth:`Tokens.listed`)."""
        self.migrate()
        with self._reading() as conn:
            return self.tokens.listed(conn, self.tokens.clock())

    def revoke_tokens(self, which: str, every: bool = False) -> list[dict[str, Any]]:
        """Revoke the token ``which`` names (a prefix, the token, or its holder's name;
        a name several hold needs ``every``): every process refuses it within a second
        (:meth:`Tokens.revoke`). Returns those revoked."""
        self.migrate()
        with self._exclusive, self._lock.transaction() as conn:
            return self.tokens.revoke(conn, which, self.tokens.clock(), every)

    def migrate(self) -> None:
        """Bring the database's schema to the newest."""
        with self._exclusive, self._lock.transaction() as conn:
            upgrade(conn)

    def _require_robot(self, robot: str) -> None:
        """Refuse a robot the fleet does not hold (read from the log when not loaded)."""
        if self._fleet is None:
            if self.dialect.missing(create=False) is None:  # (connecting makes a file)
                with self.read_engine.connect() as conn:
                    seeded = (sa.inspect(conn).has_table("models")
                              and not _empty(conn, db.models))
            else:
                seeded = False
            if not seeded:
                raise InputError(f"the database serves no fleet yet, so no robot "
                                 f"'{robot}': socm serve MODEL --db URL seeds it",
                                 ("robot",), code="unknown_robot")
            self.migrate()
            self._rebuild()
        names = self.read(lambda fleet, now: list(fleet.robots))
        if robot not in names:
            raise unknown("robot", robot, names, ("robot",))

    # -- inside ----------------------------------------------------------------------------
    @contextlib.contextmanager
    def _reading(self) -> Iterator[sa.Connection]:
        """A read connection, beside the fleet's operations."""
        with self._concurrent, self.read_engine.connect() as conn:
            yield conn

    def _refresh(self) -> None:
        """Apply what other processes committed, asking the database only when it may
        hold some (on PostgreSQL, when a commit was notified)."""
        if self.dialect.notified_newer(self.fleet.seq):
            with self.read_engine.connect() as conn:
                self._catch_up(conn)

    def _catch_up(self, conn: sa.Connection) -> None:
        """Apply the events other processes committed since this one last looked."""
        fleet = self.fleet
        if not self.log.newer_than(conn, fleet.seq):
            return
        events = self.log.read(conn, fleet.seq)
        if events and events[0].seq != fleet.seq + 1:  # (the log has no gaps of its own)
            self._rebuild()  # compacted past what this process had read: from its snapshot
            raise Unavailable(f"this process had fallen behind a compaction of the event "
                              f"log (it had read up to {fleet.seq}, the log now begins at "
                              f"{events[0].seq}); it has rebuilt its fleet: retry")
        for event in events:
            model_id = event.data.get("model_id") if event.type == "model_changed" else None
            if model_id is not None and model_id != self.model_id:
                fleet.use_model(models.load(conn, model_id))
                self.model_id = model_id
            fleet.apply(event)
            robot = fleet.robots.get(event.robot or "")
            if robot is not None and event.type in _HEARD and \
                    not event.reason.startswith("stale"):
                # heard now, on this process's clock (not the other process's stamp)
                robot.last_report = max(self.clock(), robot.last_report)

    def _rebuild(self, grace: bool = False) -> None:
        """The fleet from the latest snapshot and the events after it, or from the whole
        log (on opening, and after a failed write). With ``grace``, every robot not
        offline has a full heartbeat timeout to report again."""
        with self.read_engine.connect() as conn:
            fleet, model_id = self._read_back(conn)
            with self._exclusive:  # (a moment: the fleet is read, its heartbeats and swap)
                self.model_id = model_id
                self.heartbeats.forget_rows()
                self.heartbeats.refresh(conn, fleet.robots)
                self._fleet, self._reading_back = fleet, False
        if grace:  # (from now on this clock: a stamp of another clock may be ahead)
            now = self.clock()
            for robot in fleet.robots.values():
                if robot.status != "offline":
                    robot.last_report = now

    def _read_back_apart(self) -> None:
        """After a write the database refused, the fleet in memory holds what was not
        committed: it is read back in a thread of its own (a long log takes seconds),
        and meanwhile every call that needs it is refused at once (503, retry) while the
        event loop, ``/health`` and the event streams run on."""
        self._reading_back = True  # (first: a reader that sees no fleet sees why)
        self._fleet = None

        def read_back() -> None:
            wait = 0.05
            while not self._closing.is_set():
                try:
                    self._rebuild()
                    return
                except Exception as exc:  # (the database still away: again, later)
                    logging.getLogger("socm.service").warning(
                        "reading the fleet back failed (%s); again in %.2f s", exc, wait)
                    self._closing.wait(wait)
                    wait = min(2.0, wait * 2)

        threading.Thread(target=read_back, name="socm-read-back", daemon=True).start()

    def _read_back(self, conn: sa.Connection) -> tuple[Fleet, int]:
        """A new fleet from the database (:meth:`_rebuild`'s), touching nothing of the
        store's; and the model it allocates with."""
        snapshot = self.snapshots.latest(conn)
        model_id = self.log.last_model_id(
            conn, None if snapshot is None else snapshot.get("model_id"))
        model = models.load(conn, model_id)

        def new() -> Fleet:
            return Fleet(model, self.heartbeat_timeout, speed=self.speed,
                         keep_finished=KEEP_FINISHED, load_task=self._stored_task,
                         find_request=self._stored_request)
        fleet, after = new(), 0
        if snapshot is not None:
            try:
                restore(fleet, snapshot)
                after = fleet.seq
            except (ValueError, KeyError, TypeError) as exc:  # the whole log, then
                logging.getLogger("socm.service").warning(
                    "snapshot at seq %s not read (%s): replaying the log",
                    snapshot.get("seq"), exc)
                fleet = new()
        if after == 0:  # (the whole log: it must begin at the beginning)
            first = conn.execute(sa.select(sa.func.min(db.events.c.seq))).scalar()
            if first is not None and first > 1:
                raise InputError(f"the event log was compacted (it begins at event "
                                 f"{first}) and no snapshot of it can be read: restore "
                                 "the database from a backup", ("db",),
                                 code="invalid_input")
        self.log.replay(conn, fleet, after)
        return fleet, model_id

    def _stored_task(self, task_id: str) -> TaskState:
        """A task the fleet no longer holds, from its events (by the index on ``task``);
        one whose events were compacted away is not found."""
        with self.read_engine.connect() as conn:
            events = self.log.read(conn, task=task_id)
        if not events or events[0].type != EventType.TASK_SUBMITTED:
            raise FleetError(f"no task '{task_id}' (its events were compacted away)",
                             ("tasks", task_id), code="not_found")
        return TaskState.replayed(events)

    def _stored_request(self, request_id: str) -> str | None:
        """The task a ``request_id`` made, for a task the fleet no longer holds. A
        submit asks, in its write transaction: the table is current."""
        return self.log.request_task(self._lock.conn, request_id)


#: The events that are a robot heard from.
_HEARD = frozenset({EventType.ROBOT_REPORTED, EventType.ROBOT_REGISTERED})


class SteadyClock:
    """The wall clock's time when the process started, advanced by a monotonic clock
    since: a step of the system's clock (back or forward) does not move it, so the
    silences measured on it (heartbeats) are true durations, and its readings, in
    events for people, stay the wall clock's (off by any step made while it runs)."""

    def __init__(self, wall: Callable[[], float] = time.time,
                 steady: Callable[[], float] = time.monotonic):
        self._steady = steady
        self._offset = wall() - steady()

    def __call__(self) -> float:
        return self._offset + self._steady()


def _database_failed(exc: BaseException) -> bool:
    """Did the database fail the write (not the command refuse it)?"""
    return isinstance(exc, sa.exc.SQLAlchemyError) or (
        isinstance(exc, InputError) and exc.code == "unavailable")


def _reported(name: str, state: dict[str, Any]
              ) -> Callable[[Fleet, float], tuple[dict, list[Event]]]:
    """The command of a robot's report that is more than a heartbeat."""
    def command(fleet: Fleet, now: float) -> tuple[dict, list[Event]]:
        events = fleet.report(name, now, **state)
        return robot_out(fleet.robot(name), now, fleet.heartbeat_timeout), events
    return command


def _empty(conn: sa.Connection, table: sa.Table) -> bool:
    return conn.execute(sa.select(sa.func.count()).select_from(table)).scalar() == 0
