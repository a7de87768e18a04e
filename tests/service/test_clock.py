"""Silence is measured on a steady clock: the system's clock stepped back does not keep a
silent robot's task, stepped forward it does not make every robot stale; and a
heartbeat another process wrote counts from when this one saw it."""

from __future__ import annotations

import pytest

from socm.service import FleetStore
from socm.service.store import SteadyClock


class Clocks:
    """A wall clock that can be stepped, and a monotonic one that only advances."""

    def __init__(self, wall: float = 1_800_000_000.0):
        self.wall, self.steady = wall, 100.0

    def advance(self, seconds: float) -> None:
        self.wall += seconds
        self.steady += seconds

    def step_wall(self, seconds: float) -> None:
        self.wall += seconds


def test_a_steady_clock_ignores_steps_of_the_wall_clock():
    clocks = Clocks()
    clock = SteadyClock(lambda: clocks.wall, lambda: clocks.steady)
    assert clock() == clocks.wall
    clocks.step_wall(-3600)
    clocks.advance(2.5)
    assert clock() == 1_800_000_002.5


def _store(tmp_path, paper_file, clocks, name="fleet.db", model=True):
    store = FleetStore(f"sqlite:///{tmp_path / name}", heartbeat_timeout=30,
                       clock=SteadyClock(lambda: clocks.wall, lambda: clocks.steady))
    store.open(paper_file.read_bytes() if model else None)
    return store


def _statuses(store):
    return {n: r.status for n, r in store.read(lambda fleet, now: fleet.robots).items()}


@pytest.mark.parametrize("step", [-3600.0, 3600.0])
def test_silence_is_measured_in_true_seconds_whatever_the_wall_clock_does(
        tmp_path, paper_file, step):
    clocks = Clocks()
    store = _store(tmp_path, paper_file, clocks)
    try:
        store.report("Robot #2", status="idle")
        door = store.write(lambda fleet, now: (fleet.submit("Door", now)[0], []))
        assert door.assigned_to == ["Robot #2"]
        clocks.step_wall(step)  # back: silence would never end; forward: it would at once
        clocks.advance(10)
        store.sweep()
        robot = store.fleet.robots["Robot #2"]  # 10 s of silence: fine
        assert robot.status == "idle" and robot.task == door.id
        clocks.advance(25)  # 35 s since its report
        store.sweep()
        assert _statuses(store)["Robot #2"] == "offline"
        assert store.fleet.tasks[door.id].status == "queued"
    finally:
        store.close()


def test_a_heartbeat_of_another_process_counts_from_when_it_was_seen(tmp_path, paper_file):
    # two processes whose clocks differ by an hour (started on either side of a step)
    ahead, behind = Clocks(1_800_003_600.0), Clocks()
    first = _store(tmp_path, paper_file, behind)
    second = _store(tmp_path, paper_file, ahead, model=False)
    try:
        first.report("Robot #1", status="idle")  # an event: stamped on first's clock
        first.report("Robot #1", status="idle")  # a bare heartbeat
        first.flush_heartbeats()
        second.sweep()  # an hour "late" on second's clock, yet heard just now
        assert _statuses(second)["Robot #1"] == "idle"
        for clocks in (ahead, behind):
            clocks.advance(20)
        first.report("Robot #1", status="idle")
        first.flush_heartbeats()
        second.sweep()  # (its sweeper looks every second)
        for clocks in (ahead, behind):
            clocks.advance(20)  # 20 s since that heartbeat, 40 s since the first
        second.sweep()
        assert _statuses(second)["Robot #1"] == "idle"
        for clocks in (ahead, behind):
            clocks.advance(15)
        second.sweep()
        assert _statuses(second)["Robot #1"] == "offline"
    finally:
        first.close()
        second.close()
