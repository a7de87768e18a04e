"""The ``ranked`` planner decides incrementally (the kinds a change touched) exactly as a
scan of the whole queue would, over random command sequences; and a decision looks
at what changed, not at what waits."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from socm.fleet import Fleet
from socm.fleet.dispatch import LiveView
from socm.planners.ranked import RankedPlanner

FEATURES = ["Infrared", "Camera", "Pan-tilt", "Battery >3h", "Land", "Ultrasonic", "Arm",
            "Mobile", "Deploy O2", "Fast", "Aquatic"]
TASKS = ["Door", "PU", "Fire-D", "Stairs"]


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


def said(events) -> list[tuple]:
    return [(e.type, e.robot, e.task, e.reason, tuple(e.data.get("robots", ())))
            for e in events]


command = st.one_of(
    st.tuples(st.just("submit"), st.sampled_from(TASKS + ["Arm+Aquatic", "Camera"]),
              st.sampled_from(["allocate", "refuse", "coalition"]), st.integers(0, 2)),
    st.tuples(st.sampled_from(["complete", "fail", "cancel", "start"]), st.integers(0, 40)),
    st.tuples(st.just("report"), st.integers(0, 5),
              st.sampled_from(["idle", "offline", "charging", "error"])),
    st.tuples(st.just("capabilities"), st.integers(0, 5),
              st.lists(st.sampled_from(FEATURES), min_size=1, max_size=4, unique=True)),
)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.data_too_large])
@given(robots=st.lists(st.lists(st.sampled_from(FEATURES), min_size=1, max_size=5,
                                unique=True), min_size=1, max_size=6),
       commands=st.lists(command, min_size=1, max_size=60))
def test_incremental_decisions_equal_a_scan_of_the_whole_queue(paper, robots, commands):
    incremental, scanning = fleets(paper, robots)
    for now, cmd in enumerate(commands, 1):
        results = []
        for fleet in (incremental, scanning):
            results.append(said(_run(fleet, cmd, float(now))))
        assert results[0] == results[1], cmd
    assert {t.id: (t.status, t.assigned_to) for t in incremental.tasks.values()} == \
        {t.id: (t.status, t.assigned_to) for t in scanning.tasks.values()}


def _run(fleet: Fleet, cmd: tuple, now: float):
    kind = cmd[0]
    if kind == "submit":
        _, task, policy, priority = cmd
        query = {"requires": task.split("+")} if "+" in task or task == "Camera" else task
        return fleet.submit(query, now, policy=policy, priority=priority)[1]
    if kind == "report":
        names = sorted(fleet.robots)
        return fleet.report(names[cmd[1] % len(names)], now, status=cmd[2])
    if kind == "capabilities":
        names = sorted(fleet.robots)
        return fleet.report(names[cmd[1] % len(names)], now, capabilities=cmd[2])
    held = sorted((t.id for t in fleet.tasks.values()
                   if t.status in ("dispatched", "underway")), key=lambda i: int(i[5:]))
    if kind == "cancel":
        held += sorted(t.id for t in fleet.queue())
    if not held:
        return []
    task_id = held[cmd[1] % len(held)]
    if kind == "start":
        return fleet.start(task_id, now) if fleet.tasks[task_id].status == "dispatched" else []
    return getattr(fleet, kind)(task_id, now)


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
    looked = []
    view_task = LiveView.task

    def counting(self, task_id):
        looked.append(task_id)
        return view_task(self, task_id)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("socm.fleet.dispatch.LiveView.task", counting)
        door, _ = fleet.submit({"requires": ["Arm"]}, 3.0)
        assert door.assigned_to == ["land"]
        fleet.complete(door.id, 4.0)  # the land robot is free again: nothing it can do
    assert len(looked) <= 4
