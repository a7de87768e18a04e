"""A fleet from a snapshot plus the events after it is the fleet from the whole log, over
random command sequences cut anywhere (and a snapshot survives JSON)."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from socm.fleet import Fleet
from socm.fleet.snapshot import VERSION, restore, take

FEATURES = ["Infrared", "Camera", "Pan-tilt", "Battery >3h", "Land", "Ultrasonic", "Arm",
            "Mobile", "Deploy O2", "Fast", "Aquatic"]

command = st.one_of(
    st.tuples(st.just("submit"), st.sampled_from(["Door", "PU", "Fire-D", "Stairs"]),
              st.sampled_from(["allocate", "refuse", "coalition"]), st.integers(0, 2),
              st.one_of(st.none(), st.integers(0, 40)),
              st.one_of(st.none(), st.text("abc", min_size=1, max_size=3))),
    st.tuples(st.sampled_from(["complete", "fail", "cancel", "start"]), st.integers(0, 40)),
    st.tuples(st.just("report"), st.integers(0, 5),
              st.sampled_from(["idle", "offline", "charging", "error"]),
              st.one_of(st.none(), st.floats(0, 1)), st.booleans()),
    st.tuples(st.just("register"), st.lists(st.sampled_from(FEATURES), min_size=1,
                                             max_size=4, unique=True)),
)


def _run(fleet: Fleet, cmd: tuple, now: float) -> list:
    kind = cmd[0]
    names = sorted(fleet.robots)
    if kind == "submit":
        _, task, policy, priority, start, request = cmd
        try:
            return fleet.submit(task, now, policy=policy, priority=priority,
                                earliest_start=None if start is None else float(start),
                                request_id=request)[1]
        except Exception:  # (a request id reused for another submission: a conflict)
            return []
    if kind == "register":
        return fleet.register_robot(f"R{len(names)}", cmd[1], now,
                                    location={"x": float(len(names)), "y": 0.0})
    if kind == "report":
        _, i, status, battery, moved = cmd
        return fleet.report(names[i % len(names)], now, status=status, battery=battery,
                            location={"x": now, "y": 1.0} if moved else None)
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


def replayed(model, events, keep: int) -> Fleet:
    fleet = Fleet(model, heartbeat_timeout=1e9, keep_finished=keep)
    for event in events:
        fleet.apply(event)
    return fleet


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.data_too_large])
@given(commands=st.lists(command, min_size=1, max_size=50), cut=st.floats(0, 1),
       keep=st.integers(1, 6))
def test_a_snapshot_and_the_tail_give_the_fleet_of_the_whole_log(paper, commands, cut, keep):
    live = Fleet(paper, heartbeat_timeout=1e9, keep_finished=keep)
    events = []
    for name in ("Robot #1", "Robot #2"):
        events += live.register_robot(name, FEATURES[:5] if name == "Robot #1"
                                      else FEATURES[5:8], 0.0)
    for now, cmd in enumerate(commands, 1):
        events += _run(live, cmd, float(now))
    events = [replace(event, seq=seq) for seq, event in enumerate(events, 1)]
    k = int(cut * len(events))
    head = replayed(paper, events[:k], keep)
    data = json.loads(json.dumps(take(head)))  # (as a store keeps it)
    restored = Fleet(paper, heartbeat_timeout=1e9, keep_finished=keep)
    restore(restored, data)
    for event in events[k:]:
        restored.apply(event)
    whole = replayed(paper, events, keep)
    assert take(restored) == take(whole)
    # and it decides as the fleet of the whole log does
    assert [(e.type, e.task, e.robot) for e in restored.decide(len(commands) + 5.0)] == \
        [(e.type, e.task, e.robot) for e in whole.decide(len(commands) + 5.0)]


def test_a_snapshot_of_another_version_is_refused(paper):
    fleet = Fleet(paper)
    data = take(fleet)
    with pytest.raises(ValueError, match="version"):
        restore(Fleet(paper), {**data, "version": VERSION + 1})
