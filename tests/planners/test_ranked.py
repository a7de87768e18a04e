"""The ``ranked`` planner decides incrementally (the kinds a change touched) exactly as a
scan of the whole queue would, over random command sequences; and a decision looks
at what changed, not at what waits."""

from __future__ import annotations

import contextlib

import pytest
from fleet_commands import COMMAND, ROBOTS, run
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from socm.fleet import Fleet
from socm.fleet.dispatch import LiveView
from socm.planners.ranked import RankedPlanner


class ScanningPlanner(RankedPlanner):
    """The same rule, forgetting everything before each decision: a scan of the queue."""

    def plan(self, view):
        self._generation = None
        return super().plan(view)


def fleets(paper, robots: list[list[str]]) -> list[Fleet]:
    out = []
    for planner in (RankedPlanner(), ScanningPlanner()):
        fleet = Fleet(paper, heartbeat_timeout=1e9, planner=planner)
        for i, caps in enumerate(robots):
            fleet.register_robot(f"R{i}", caps, now=0.0)
        out.append(fleet)
    return out


@contextlib.contextmanager
def looking():
    """The ids of the tasks a decision looks at (``LiveView.task``), while inside."""
    looked: list[str] = []
    view_task = LiveView.task

    def counting(self, task_id):
        looked.append(task_id)
        return view_task(self, task_id)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("socm.fleet.dispatch.LiveView.task", counting)
        yield looked


def said(events) -> list[tuple]:
    return [(e.type, e.robot, e.task, e.reason, tuple(e.data.get("robots", ())))
            for e in events]


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.data_too_large])
@given(robots=ROBOTS, commands=st.lists(COMMAND, min_size=1, max_size=60))
def test_incremental_decisions_equal_a_scan_of_the_whole_queue(paper, robots, commands):
    incremental, scanning = fleets(paper, robots)
    for now, cmd in enumerate(commands, 1):
        results = []
        for fleet in (incremental, scanning):
            results.append(said(run(fleet, cmd, float(now))))
        assert results[0] == results[1], cmd
    assert {t.id: (t.status, t.assigned_to) for t in incremental.tasks.values()} == \
        {t.id: (t.status, t.assigned_to) for t in scanning.tasks.values()}


def test_a_freed_robot_looks_only_at_the_kinds_it_could_serve(paper):
    """10,000 queued tasks only an aquatic robot could do, and one that cannot: a task
    the free robot can do goes out without the others being looked at."""
    fleet = Fleet(paper, heartbeat_timeout=1e9)
    fleet.register_robot("boat", ["Aquatic"], now=0.0, status="offline")
    with fleet.deferred():
        for _ in range(10_000):
            fleet.submit({"requires": ["Aquatic"]}, 1.0, policy="refuse")
        fleet.register_robot("land", ["Camera", "Arm", "Mobile", "Land"], now=1.0)
    fleet.decide(2.0)  # (the first decision reads the whole queue, once)
    assert sum(t.status == "queued" for t in fleet.tasks.values()) == 10_000
    with looking() as looked:
        door, _ = fleet.submit({"requires": ["Arm"]}, 3.0)
        assert door.assigned_to == ["land"]
        fleet.complete(door.id, 4.0)  # the land robot is free again: nothing it can do
    assert len(looked) <= 4


@pytest.mark.parametrize("policy", ["refuse", "coalition", "allocate"])
def test_a_task_waiting_for_a_busy_robot_goes_when_it_is_freed(paper, policy):
    fleet = Fleet(paper, heartbeat_timeout=1e9)
    fleet.register_robot("A", ["Camera", "Arm", "Mobile", "Land", "Ultrasonic"], now=0.0)
    fleet.register_robot("B", ["Fast"], now=0.0)
    first, _ = fleet.submit({"requires": ["Arm"]}, 1.0, policy=policy)
    waiting, _ = fleet.submit({"requires": ["Arm", "Camera"]}, 2.0, policy=policy)
    assert (first.assigned_to, waiting.status) == (["A"], "queued")
    fleet.complete(first.id, 3.0)
    assert (waiting.status, waiting.assigned_to) == ("dispatched", ["A"])


def test_a_freed_robot_that_cannot_do_a_task_alone_skips_tasks_that_need_one(paper):
    """500 kinds of task (distinct weights) that only a robot alone may do (``refuse``),
    and only an offline one can: a robot that covers part of them, freed, looks at
    none of them."""
    fleet = Fleet(paper, heartbeat_timeout=1e9)
    fleet.register_robot("amphibian", ["Arm", "Aquatic"], now=0.0, status="offline")
    fleet.register_robot("land", ["Camera", "Arm", "Mobile", "Land"], now=0.0)
    with fleet.deferred():
        for i in range(500):
            fleet.submit({"requires": {"Arm": 0.5 + i / 2000, "Aquatic": 1.0}}, 1.0,
                         policy="refuse")
    fleet.decide(2.0)
    door, _ = fleet.submit({"requires": ["Camera"]}, 3.0)
    assert door.assigned_to == ["land"]
    with looking() as looked:
        fleet.complete(door.id, 4.0)  # land is free: it cannot do any of the 500 alone
    assert looked == [] and sum(t.status == "queued" for t in fleet.tasks.values()) == 500
