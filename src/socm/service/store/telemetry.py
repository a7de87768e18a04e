"""Heartbeats: each robot's latest report (the ``heartbeats`` table, a row per robot).

A report that changes nothing needs no event, only its time: such heartbeats are
kept in memory and written together (:meth:`Heartbeats.flush`), so a fleet's
once-a-second reports do not each take the database's write lock.

Silence is measured on this process's clock: a heartbeat another process wrote
counts from when this one first saw it (:meth:`Heartbeats.refresh`), not from the
time that process stamped it, whose clock may differ from this one's.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager

import sqlalchemy as sa

from ...fleet import RobotState
from .. import db
from .dialect import Dialect

__all__ = ["Heartbeats"]


class Heartbeats:
    """Robots' latest reports, those not yet written kept in memory."""

    def __init__(self, dialect: Dialect):
        self.pending: dict[str, float] = {}  # robot -> its latest report, not yet written
        self._stored: dict[str, float] = {}  # robot -> its row's value, as last seen here
        self._upsert = dialect.upsert(db.heartbeats, ["last_report"])

    def beat(self, name: str, robot: RobotState, now: float) -> None:
        """``robot`` (named ``name``) reported at ``now``, changing nothing: kept here."""
        robot.last_report = self.pending[name] = max(robot.last_report, now)

    def write(self, conn: sa.Connection, beats: dict[str, float]) -> None:
        """Write ``beats`` (robot -> time), a row per robot, in one statement."""
        conn.execute(self._upsert, [{"robot": r, "last_report": t} for r, t in beats.items()])
        self._stored.update(beats)

    def flush(self, transaction: Callable[[], AbstractContextManager[sa.Connection]]) -> None:
        """Write the pending heartbeats in a ``transaction``; if it fails, they stay
        pending for the next flush."""
        if not self.pending:
            return
        beats, self.pending = self.pending, {}
        try:
            with transaction() as conn:
                self.write(conn, beats)
        except BaseException:
            for robot, at in beats.items():
                self.pending[robot] = max(at, self.pending.get(robot, at))
            raise

    def refresh(self, conn: sa.Connection, robots: dict[str, RobotState],
                now: float | None = None) -> None:
        """Bring ``robots`` up to their stored heartbeats (another process may have had
        them) and to those pending here. With ``now``, a row changed since this process
        last saw it is a heartbeat heard ``now`` (whatever time it holds: another
        process's clock); without (on opening), its time is taken as it is."""
        rows = conn.execute(sa.select(db.heartbeats.c.robot, db.heartbeats.c.last_report))
        for name, at in rows:
            robot = robots.get(name)
            if robot is not None and self._stored.get(name) != at:
                heard = at if now is None or name not in self._stored else now
                robot.last_report = max(robot.last_report, heard)
            self._stored[name] = at
        for name, at in self.pending.items():
            if (robot := robots.get(name)) is not None:
                robot.last_report = max(robot.last_report, at)
