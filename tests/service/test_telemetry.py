"""Heartbeats are not history: a robot's battery and location are current state, kept in
the heartbeats table (written with the other heartbeats, off the write lock), not one
event per report; a battery crossing a tenth of a charge is an event. A store opened
again, or another process's, sees the latest battery and location."""

from __future__ import annotations

import pytest

from socm.service import FleetStore


@pytest.fixture
def url(tmp_path, paper_file):
    url = f"sqlite:///{tmp_path / 'fleet.db'}"
    store = FleetStore(url)
    store.open(paper_file.read_bytes(), "paper.npz")
    store.close()
    return url


def test_reports_of_battery_and_location_are_state_not_events(url):
    store = FleetStore(url)
    store.open()
    store.report("Robot #1", status="idle", battery=0.95, location={"x": 0.0, "y": 0.0})
    first = store.fleet.seq
    for i in range(1, 200):  # a robot driving, its battery draining within 90-100 %
        robot = store.report("Robot #1", battery=0.95 - i / 10_000,
                             location={"x": i / 10, "y": 1.0})
        assert robot["battery"] == pytest.approx(0.95 - i / 10_000)
    assert store.fleet.seq == first  # no event, no commit
    assert store.fleet.robots["Robot #1"].location == {"x": 19.9, "y": 1.0}
    store.report("Robot #1", battery=0.89, location={"x": 20.0, "y": 1.0})  # below 90 %
    [event] = store.events_after(first)
    assert event["type"] == "robot_reported"
    assert event["data"] == {"battery": 0.89, "location": {"x": 20.0, "y": 1.0}}
    store.report("Robot #1", battery=0.88, location={"x": 25.0, "y": 1.0})
    store.flush_heartbeats()  # (the sweeper does, every period)

    other = FleetStore(url)  # another process, or this one started again
    other.open()
    robot = other.fleet.robots["Robot #1"]
    assert (robot.battery, robot.location) == (0.88, {"x": 25.0, "y": 1.0})
    store.report("Robot #1", battery=0.87, location={"x": 30.0, "y": 2.0})
    store.flush_heartbeats()
    other.sweep()  # reads every robot's last heartbeat
    robot = other.fleet.robots["Robot #1"]
    assert (robot.battery, robot.location) == (0.87, {"x": 30.0, "y": 2.0})
    other.close()
    store.close()


def test_a_report_that_is_an_event_carries_the_battery_and_location_then(url):
    store = FleetStore(url)
    store.open()
    store.report("Robot #2", status="idle", battery=0.5)
    seq = store.fleet.seq
    store.report("Robot #2", status="charging", battery=0.52, location={"x": 3.0, "y": 4.0})
    [event] = store.events_after(seq)
    assert event["data"] == {"status": "charging", "battery": 0.52,
                             "location": {"x": 3.0, "y": 4.0}}
    store.close()


def test_a_heartbeat_kept_back_does_not_overwrite_a_newer_one_written(url):
    store = FleetStore(url)
    store.open()
    store.report("Robot #3", status="idle", battery=0.95)
    store.report("Robot #3", battery=0.94)  # a heartbeat, kept back to be written
    store.report("Robot #3", status="charging", battery=0.5)  # an event: written now
    store.flush_heartbeats()  # (the one kept back is older: not written over it)
    other = FleetStore(url)
    other.open()
    assert other.fleet.robots["Robot #3"].battery == 0.5
    other.close()
    store.close()


def test_a_heartbeat_older_than_a_dispatch_keeps_where_the_robot_was_sent(url):
    """Another process's heartbeat, written after this one sent the robot to a task's
    place but heard before, does not undo the destination (planners time the travel
    from it); one heard after does."""
    from service_helpers import Clock

    clock = Clock()
    one, other = FleetStore(url, clock=clock), FleetStore(url, clock=clock)
    one.open()
    other.open()
    other.report("Robot #2", status="idle", location={"x": 0.0, "y": 0.0})
    clock.advance(1.0)
    other.report("Robot #2", location={"x": 1.0, "y": 0.0})  # a heartbeat, kept back
    clock.advance(1.0)
    one.read(lambda fleet, now: None)  # (caught up with the status)
    door = one.write(lambda fleet, now: (lambda t: (t[0], t[1]))(
        fleet.submit("Door", now, location={"x": 9.0, "y": 9.0})))
    assert door.assigned_to == ["Robot #2"]
    robot = one.fleet.robots["Robot #2"]
    assert robot.bound_for == {"x": 9.0, "y": 9.0}
    other.flush_heartbeats()  # the older heartbeat reaches the database now
    one.sweep()
    assert robot.location == {"x": 1.0, "y": 0.0} and robot.bound_for == {"x": 9.0, "y": 9.0}
    clock.advance(1.0)
    other.report("Robot #2", location={"x": 2.0, "y": 0.0})  # heard after it was sent
    other.flush_heartbeats()
    one.sweep()
    assert robot.location == {"x": 2.0, "y": 0.0} and robot.bound_for is None
    one.close()
    other.close()
