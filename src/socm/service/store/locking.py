"""The store's locks: the process's fleet mutex (:class:`Guard`) and the database-wide
write lock (:class:`WriteLock`: ``BEGIN IMMEDIATE`` on SQLite, a transaction-level
advisory lock on PostgreSQL, held to the commit), and :class:`Unavailable`, what a
database that does not answer becomes."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from types import TracebackType

import sqlalchemy as sa

from ...core.errors import InputError
from .dialect import Dialect

__all__ = ["Guard", "Unavailable", "WriteLock", "read_only"]


class Unavailable(InputError):
    """The database did not answer (HTTP 503); nothing was acknowledged."""

    default_code = "unavailable"


class Guard:
    """The process's fleet mutex (when given), and database errors as :class:`Unavailable`.
    Reentrant: it keeps no state of its own between entering and leaving."""

    def __init__(self, mutex: threading.RLock | None = None):
        self.mutex = mutex

    def __enter__(self) -> Guard:
        if self.mutex is not None:
            self.mutex.acquire()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self.mutex is not None:
            self.mutex.release()
        if isinstance(exc, sa.exc.DBAPIError | sa.exc.TimeoutError):
            cause = getattr(exc, "orig", exc)
            if read_only(cause):  # a retry would fail alike
                raise Unavailable(f"the database is read-only ({cause}); nothing was "
                                  "changed") from None
            raise Unavailable(f"the database did not answer ({type(cause).__name__}); "
                              "nothing was changed; retry") from None


def read_only(error: BaseException) -> bool:
    """Is ``error`` (a driver's) a write refused by a read-only database: SQLite's
    ``SQLITE_READONLY``, PostgreSQL's SQLSTATE 25006 (a read-only transaction, a hot
    standby)?"""
    return (getattr(error, "sqlstate", None) == "25006"
            or "readonly database" in str(error) or "read-only" in str(error))


class WriteLock:
    """Write transactions that hold the database-wide write lock to their commit: writes
    are serial across all processes (and, under the fleet's mutex, in this one)."""

    def __init__(self, engine: sa.Engine, dialect: Dialect):
        self.engine, self.dialect = engine, dialect
        self._conn: sa.Connection | None = None

    @contextlib.contextmanager
    def transaction(self) -> Iterator[sa.Connection]:
        """A transaction holding the lock, committed on leaving (rolled back on an error)."""
        with self.engine.begin() as conn:
            self.dialect.lock(conn)
            self._conn = conn
            try:
                yield conn
            finally:
                self._conn = None

    @property
    def conn(self) -> sa.Connection:
        """The connection of the transaction under way (a command asks on it)."""
        if self._conn is None:
            raise RuntimeError("no write transaction is under way")
        return self._conn
