"""Heartbeats: each robot's latest report (the ``heartbeats`` table, a row per robot):
when it was heard, and its battery and location then.

A report that changes nothing an event records (its status, capabilities,
actions, or a battery crossing a step: :meth:`Fleet.report_changes`) needs no
event, only its time, battery and location, the robot's current state: such
heartbeats are kept in memory and written together (:meth:`Heartbeats.flush`),
so a fleet's once-a-second reports neither take the database's write lock each
nor grow the event log. A fleet rebuilt from the log takes its robots' batteries
and locations from here.

Silence is measured on this process's clock: a heartbeat another process wrote
counts from when this one first saw it (:meth:`Heartbeats.refresh`), not from the
time that process stamped it, whose clock may differ from this one's.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager

import sqlalchemy as sa

from ...fleet import RobotState
from ...fleet.events import Location
from .. import db
from .dialect import Dialect

__all__ = ["Heartbeats"]


#: A heartbeat: when, and the battery and location then.
Beat = tuple[float, float | None, Location | None]


class Heartbeats:
    """Robots' latest reports, those not yet written kept in memory."""

    def __init__(self, dialect: Dialect):
        self.pending: dict[str, Beat] = {}  # robot -> its latest report, not yet written
        self._stored: dict[str, Beat] = {}  # robot -> its row, as last seen here
        self._upsert = dialect.upsert(db.heartbeats, ["last_report", "battery", "location"])

    @staticmethod
    def of(robot: RobotState) -> Beat:
        """``robot``'s heartbeat as it stands."""
        return robot.last_report, robot.battery, robot.location

    def beat(self, name: str, robot: RobotState, now: float) -> None:
        """``robot`` (named ``name``) reported at ``now``, changing nothing an event
        records: kept here."""
        robot.last_report = max(robot.last_report, now)
        self.pending[name] = self.of(robot)

    def write(self, conn: sa.Connection, beats: dict[str, Beat]) -> None:
        """Write ``beats`` (robot -> heartbeat), a row per robot, in one statement of
        the transaction ``conn``; :meth:`written` once it is committed."""
        conn.execute(self._upsert, [{"robot": r, "last_report": t, "battery": b,
                                     "location": at} for r, (t, b, at) in beats.items()])

    def written(self, beats: dict[str, Beat]) -> None:
        """``beats`` are committed: a pending heartbeat no newer than one written is
        written no more (it would put back an older battery and location). (Not
        before the commit: one that fails leaves them pending.)"""
        self._stored.update(beats)
        for robot, beat in beats.items():
            if robot in self.pending and self.pending[robot][0] <= beat[0]:
                del self.pending[robot]

    def forget_rows(self) -> None:
        """Take every stored row as new at the next :meth:`refresh` (a fleet rebuilt from
        the log has none of their batteries and locations)."""
        self._stored.clear()

    def flush(self, transaction: Callable[[], AbstractContextManager[sa.Connection]]) -> None:
        """Write the pending heartbeats in a ``transaction``; if it fails, they stay
        pending for the next flush (unless a newer one came meanwhile)."""
        if not self.pending:
            return
        beats, self.pending = self.pending, {}
        try:
            with transaction() as conn:
                self.write(conn, beats)
            self.written(beats)
        except BaseException:
            for robot, beat in beats.items():
                if robot not in self.pending or self.pending[robot][0] < beat[0]:
                    self.pending[robot] = beat
            raise

    def refresh(self, conn: sa.Connection, robots: dict[str, RobotState],
                now: float | None = None) -> None:
        """Bring ``robots`` up to their stored heartbeats (another process may have had
        them) and to those pending here. With ``now``, a row changed since this process
        last saw it is a heartbeat heard ``now`` (whatever time it holds: another
        process's clock); without (on opening), its time is taken as it is."""
        h = db.heartbeats.c
        rows = conn.execute(sa.select(h.robot, h.last_report, h.battery, h.location))
        for name, at, battery, location in rows:
            beat = (at, battery, location)
            robot = robots.get(name)
            if robot is not None and self._stored.get(name) != beat:
                heard = at if now is None or name not in self._stored else now
                robot.last_report = max(robot.last_report, heard)
                _take(robot, at, battery, location)
            self._stored[name] = beat
        for name, (at, battery, location) in self.pending.items():
            if (robot := robots.get(name)) is not None:
                robot.last_report = max(robot.last_report, at)
                _take(robot, at, battery, location)


def _take(robot: RobotState, at: float, battery: float | None,
          location: Location | None) -> None:
    """A heartbeat of time ``at``: its battery and location as the robot's own (those
    it does not say, as they were); where it was sent stays, unless it was heard after
    it was sent (a heartbeat flushed late by another process predates it)."""
    if battery is not None:
        robot.battery = battery
    if location is not None and location != robot.location:
        robot.location = {"x": float(location["x"]), "y": float(location["y"])}
        if at > robot.sent_at:
            robot.bound_for = None
