"""A fleet from a snapshot plus the events after it is the fleet from the whole log, over
random command sequences cut anywhere (and a snapshot survives JSON)."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
from fleet_commands import COMMAND, FEATURES, run
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from socm.fleet import Fleet
from socm.fleet.snapshot import VERSION, restore, take


def replayed(model, events, keep: int) -> Fleet:
    fleet = Fleet(model, heartbeat_timeout=1e9, keep_finished=keep)
    for event in events:
        fleet.apply(event)
    return fleet


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.data_too_large])
@given(commands=st.lists(COMMAND, min_size=1, max_size=50), cut=st.floats(0, 1),
       keep=st.integers(1, 6))
def test_a_snapshot_and_the_tail_give_the_fleet_of_the_whole_log(paper, commands, cut, keep):
    live = Fleet(paper, heartbeat_timeout=1e9, keep_finished=keep)
    events = []
    for name in ("Robot #1", "Robot #2"):
        events += live.register_robot(name, FEATURES[:5] if name == "Robot #1"
                                      else FEATURES[5:8], 0.0)
    for now, cmd in enumerate(commands, 1):
        events += run(live, cmd, float(now))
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


def test_a_snapshot_of_version_1_is_read_with_no_time_sent(paper):
    """Version 1 had no ``sent_at``: a database compacted under it still opens."""
    fleet = Fleet(paper)
    fleet.register_robot("R", ["Land"], now=0.0)
    data = take(fleet)
    old = {**data, "version": 1,
           "robots": [{k: v for k, v in r.items() if k != "sent_at"} for r in data["robots"]]}
    restored = Fleet(paper)
    restore(restored, old)
    assert take(restored) == data and restored.robots["R"].sent_at == 0.0
