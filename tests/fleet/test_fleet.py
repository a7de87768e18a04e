"""The fleet core: dispatch, queueing, reassignment and replay, on the paper's model."""

from __future__ import annotations

from dataclasses import replace

import pytest

from socm import SOCM, InputError, Scenario
from socm.fleet import Event, Fleet, FleetError, TaskState

PAPER_ROBOTS = {
    "Robot #1": ["Infrared", "Camera", "Pan-tilt", "Battery >3h", "Land"],
    "Robot #2": ["Ultrasonic", "Camera", "Arm", "Mobile", "Land"],
    "Robot #3": ["Ultrasonic", "Deploy O2", "Fast", "Aquatic"],
}


def online(model, timeout=30.0, names=PAPER_ROBOTS) -> tuple[Fleet, list[Event]]:
    fleet = Fleet(model, heartbeat_timeout=timeout)
    events = []
    for name in names:
        events += fleet.register_robot(name, PAPER_ROBOTS[name], now=0.0)
    return fleet, events


def replayed(model, events, timeout=30.0) -> Fleet:
    fleet = Fleet(model, heartbeat_timeout=timeout)
    for event in events:
        fleet.apply(event)
    return fleet


def test_paper_tasks_go_to_the_paper_robots(paper):
    fleet, _ = online(paper)
    door, _ = fleet.submit("Door", now=1.0)
    assert door.status == "dispatched" and door.assigned_to == ["Robot #2"]
    expected = paper.allocate("Door")
    assert door.coverage == expected.coverage and door.missing == expected.missing
    stairs, _ = fleet.submit({"symbol": "Stairs"}, now=2.0)
    assert stairs.assigned_to == ["Robot #1"]  # Robot #2 is busy with Door
    assert fleet.robots["Robot #2"].task == door.id
    assert fleet.robots["Robot #1"].task == stairs.id


def test_a_task_waits_for_a_busy_robot_and_goes_when_it_frees(paper):
    fleet, _ = online(paper, names=["Robot #2"])
    first, _ = fleet.submit("Door", now=1.0)
    second, _ = fleet.submit("Door", now=2.0)
    assert second.status == "queued" and second.assigned_to == []
    fleet.start(first.id, now=3.0)
    assert first.status == "underway" and first.started == 3.0
    events = fleet.complete(first.id, now=4.0)
    assert [e.type for e in events] == ["task_completed", "task_dispatched"]
    assert second.status == "dispatched" and second.assigned_to == ["Robot #2"]


def test_the_queue_is_served_by_priority_then_age(paper):
    fleet, _ = online(paper, names=["Robot #2"])
    busy, _ = fleet.submit("Door", now=0.5)
    low, _ = fleet.submit("Door", now=1.0, priority=0)
    high, _ = fleet.submit("Door", now=2.0, priority=5)
    later_high, _ = fleet.submit("Door", now=3.0, priority=5)
    assert [t.id for t in fleet.queue()] == [high.id, later_high.id, low.id]
    fleet.complete(busy.id, now=4.0)
    assert high.status == "dispatched" and low.status == later_high.status == "queued"


def test_refuse_fails_a_task_no_robot_can_do_and_names_what_is_missing(paper):
    fleet, _ = online(paper)
    task, events = fleet.submit({"requires": ["Arm", "Aquatic"]}, now=1.0, policy="refuse")
    assert task.status == "failed" and task.assigned_to == []
    assert set(task.missing) == {"Aquatic"} or set(task.missing) == {"Arm"}
    assert events[-1].type == "task_failed" and "no robot of the fleet" in events[-1].reason
    # the same task under the default policy goes to the best partial robot
    task2, _ = fleet.submit({"requires": ["Arm", "Aquatic"]}, now=2.0)
    assert task2.status == "dispatched" and task2.coverage == 0.5


def test_a_coalition_holds_all_its_members_and_cancel_frees_them(paper):
    fleet, _ = online(paper)
    task, _ = fleet.submit({"requires": ["Arm", "Aquatic"]}, now=1.0, policy="coalition")
    assert task.status == "dispatched"
    assert sorted(task.assigned_to) == ["Robot #2", "Robot #3"]
    assert task.coverage == 1.0 and task.missing == []
    assert all(fleet.robots[n].task == task.id for n in task.assigned_to)
    fleet.cancel(task.id, now=2.0)
    assert task.status == "canceled"
    assert all(fleet.robots[n].task is None for n in PAPER_ROBOTS)


def test_a_coalition_waits_for_busy_members_rather_than_going_short(paper):
    fleet, _ = online(paper)
    door, _ = fleet.submit("Door", now=1.0)  # holds Robot #2, the only arm
    team, _ = fleet.submit({"requires": ["Arm", "Aquatic"]}, now=2.0, policy="coalition")
    assert team.status == "queued"
    fleet.complete(door.id, now=3.0)
    assert sorted(team.assigned_to) == ["Robot #2", "Robot #3"]


@pytest.mark.parametrize("status", ["offline", "error"])
def test_a_robot_lost_sends_its_task_across_the_fleet(paper, status):
    fleet, _ = online(paper)
    door, _ = fleet.submit("Door", now=1.0)
    assert door.assigned_to == ["Robot #2"]
    events = fleet.report("Robot #2", now=2.0, status=status)
    kinds = [e.type for e in events]
    assert kinds == ["robot_reported", "task_requeued", "task_dispatched"]
    assert f"robot 'Robot #2' is {status}" in events[1].reason
    assert door.status == "dispatched" and door.assigned_to != ["Robot #2"]
    assert fleet.robots["Robot #2"].task is None


def test_a_silent_robot_goes_stale_and_its_task_moves(paper):
    fleet, _ = online(paper, timeout=10.0)
    door, _ = fleet.submit("Door", now=1.0)
    for name in ("Robot #1", "Robot #3"):
        fleet.report(name, now=8.0, status="idle")
    assert fleet.sweep(now=9.0) == []  # nobody silent for 10 s yet
    events = fleet.sweep(now=10.5)
    assert fleet.robots["Robot #2"].status == "offline"
    requeue = next(e for e in events if e.type == "task_requeued")
    assert "stale" in requeue.reason and "10 s" in requeue.reason
    assert door.status == "dispatched" and door.assigned_to[0] in ("Robot #1", "Robot #3")
    # a heartbeat without a change is no event, but keeps a robot fresh
    assert fleet.report("Robot #1", now=12.0, status="working") != []
    assert fleet.report("Robot #1", now=13.0, status="working") == []
    assert fleet.robots["Robot #1"].last_report == 13.0


def test_losing_a_needed_capability_requeues_losing_a_spare_one_does_not(paper):
    fleet, _ = online(paper)
    door, _ = fleet.submit("Door", now=1.0)
    need = set(paper.allocate("Door").requirements)
    used = [f for f in PAPER_ROBOTS["Robot #2"] if f in need]
    assert "Small" not in need and used
    fleet.report("Robot #2", now=2.0, capabilities=used + ["Small"])
    events = fleet.report("Robot #2", now=2.5, capabilities=used)  # drops only a spare
    assert [e.type for e in events] == ["robot_reported"]
    assert door.assigned_to == ["Robot #2"]
    events = fleet.report("Robot #2", now=3.0, capabilities=used[1:])
    assert "task_requeued" in [e.type for e in events]
    assert "lost a capability" in next(e.reason for e in events if e.type == "task_requeued")


def test_the_same_request_id_is_one_task(paper):
    fleet, _ = online(paper)
    first, events = fleet.submit("Door", now=1.0, request_id="abc")
    again, none = fleet.submit("Door", now=2.0, request_id="abc")
    assert again is first and none == [] and len(fleet.tasks) == 1


def test_a_request_id_reused_for_another_request_is_a_conflict_naming_it(paper):
    fleet, _ = online(paper)
    first, _ = fleet.submit({"requires": {"Arm": 1.0, "Camera": 0.5}}, now=1.0,
                            request_id="abc", priority=2, labels=["x"],
                            location={"x": 1, "y": 2}, duration=5)
    same = {"priority": 2, "labels": ["x"], "location": {"x": 1.0, "y": 2.0}, "duration": 5.0}
    # the same request, its features in another order: the first task, nothing new
    again, none = fleet.submit({"requires": {"Camera": 0.5, "Arm": 1}}, now=2.0,
                               request_id="abc", **same)
    assert again is first and none == []
    for query, changed, field in (
            ({"requires": {"Arm": 1.0}}, {}, "query"),
            ({"requires": {"Arm": 1.0, "Camera": 0.5}}, {"policy": "refuse"}, "policy"),
            ({"requires": {"Arm": 1.0, "Camera": 0.5}}, {"priority": 3}, "priority"),
            ({"requires": {"Arm": 1.0, "Camera": 0.5}}, {"labels": []}, "labels"),
            ({"requires": {"Arm": 1.0, "Camera": 0.5}}, {"location": None}, "location"),
            ({"requires": {"Arm": 1.0, "Camera": 0.5}}, {"earliest_start": 9.0},
             "earliest start"),
            ({"requires": {"Arm": 1.0, "Camera": 0.5}}, {"action": {"actionType": "pick"}},
             "action")):
        with pytest.raises(FleetError) as err:
            fleet.submit(query, now=3.0, request_id="abc", **{**same, **changed})
        assert err.value.code == "conflict" and err.value.loc == ("request_id",)
        assert err.value.message.startswith(
            f"request_id 'abc' was used for task 'task-1' with another {field}")
    assert len(fleet.tasks) == 1
    # a learned task's own action, given or not, is the same request
    door, _ = fleet.submit("Door", now=4.0, request_id="door")
    assert fleet.submit("Door", now=5.0, request_id="door", action=door.action)[0] is door


def test_replaying_the_events_rebuilds_the_fleet(paper):
    fleet, log = online(paper, timeout=10.0)
    for i, query in enumerate(["Door", {"symbol": "Stairs"}, {"cue": ["Aquatic"]}, "Door"]):
        log += fleet.submit(query, now=1.0 + i, priority=i % 2, labels=["x"])[1]
    log += fleet.start("task-1", now=5.0)
    log += fleet.report("Robot #3", now=6.0, status="error", battery=0.2)
    log += fleet.complete("task-1", now=7.0, by="Robot #2")
    log += fleet.sweep(now=30.0)
    copy = replayed(paper, log, timeout=10.0)
    assert copy.tasks == fleet.tasks and copy.robots == fleet.robots


def test_switching_the_model_keeps_tasks_in_flight(paper):
    fleet, _ = online(paper)
    door, _ = fleet.submit("Door", now=1.0)
    other = SOCM(random_state=5).fit("paper")
    events = fleet.switch_model(other, now=2.0, label="retrained")
    assert events[0].type == "model_changed" and fleet.model is other
    assert door.status == "dispatched" and door.assigned_to == ["Robot #2"]
    with pytest.raises(FleetError) as err:
        fleet.switch_model(SOCM(random_state=0).fit("field"), now=3.0)
    assert err.value.code == "conflict" and fleet.model is other


def test_earliest_start_holds_a_task_until_its_time(paper):
    fleet, _ = online(paper)
    task, _ = fleet.submit("Door", now=1.0, earliest_start=5.0)
    assert task.status == "queued"
    assert fleet.sweep(now=4.0) == [] and task.status == "queued"
    fleet.sweep(now=5.0)
    assert task.status == "dispatched"


def test_errors_are_codes_and_change_nothing(paper):
    fleet, _ = online(paper)
    door, _ = fleet.submit("Door", now=1.0)
    before = len(fleet.tasks), fleet.robots["Robot #2"].task
    cases = [
        (lambda: fleet.submit("Nope", now=2.0), "unknown_task"),
        (lambda: fleet.submit({"requires": ["Wings"]}, now=2.0), "unknown_feature"),
        (lambda: fleet.submit("Door", now=2.0, policy="bid"), "invalid_choice"),
        (lambda: fleet.register_robot("Robot #1", ["Land"], now=2.0), "conflict"),
        (lambda: fleet.register_robot("R9", ["Wings"], now=2.0), "unknown_feature"),
        (lambda: fleet.report("R9", now=2.0, status="idle"), "not_found"),
        (lambda: fleet.report("Robot #1", now=2.0, status="asleep"), "invalid_choice"),
        (lambda: fleet.report("Robot #1", now=2.0, battery=1.5), "out_of_range"),
        (lambda: fleet.report("Robot #1", now=2.0, location={"x": 1}), "wrong_type"),
        (lambda: fleet.complete("task-99", now=2.0), "not_found"),
        (lambda: fleet.start(door.id, now=2.0) and fleet.start(door.id, now=2.0), "conflict"),
    ]
    for call, code in cases:
        with pytest.raises(Exception) as err:
            call()
        assert getattr(err.value, "code", None) == code, (code, err.value)
    assert (len(fleet.tasks), fleet.robots["Robot #2"].task) == before


def test_removing_a_robot_requeues_its_task(paper):
    fleet, _ = online(paper)
    door, _ = fleet.submit("Door", now=1.0)
    events = fleet.remove_robot("Robot #2", now=2.0)
    assert [e.type for e in events][:2] == ["task_requeued", "robot_removed"]
    assert "Robot #2" not in fleet.robots and door.assigned_to[0] in ("Robot #1", "Robot #3")


def test_ended_tasks_past_the_bound_leave_memory_and_read_back_from_their_events(paper):
    log: list[Event] = []

    def from_log(task_id):
        return TaskState.replayed([e for e in log if e.task == task_id])

    def from_requests(request_id):
        made = [e.task for e in log if e.type == "task_submitted"
                and e.data["request_id"] == request_id]
        return made[0] if made else None

    fleet = Fleet(paper, keep_finished=2, load_task=from_log, find_request=from_requests)
    for name in PAPER_ROBOTS:
        log += fleet.register_robot(name, PAPER_ROBOTS[name], now=0.0)
    ended = []
    for i in range(4):
        task, events = fleet.submit("Door", now=1.0 + i, request_id=f"r{i}")
        log += events
        log += fleet.start(task.id, now=1.5 + i)
        log += fleet.fail(task.id, now=1.7 + i, reason="blocked") if i == 1 else \
            fleet.complete(task.id, now=1.7 + i)
        ended.append(replace(task))  # as it ended
    still_open, events = fleet.submit("Door", now=9.0)
    log += events
    assert list(fleet.tasks) == ["task-3", "task-4", "task-5"]  # two ended, and the open
    for before in ended:  # each reads back as it was, held or not
        assert fleet.task(before.id) == before
    assert fleet.task("task-2").status == "failed" and fleet.task("task-2").reason != ""
    assert fleet.by_request == {"r2": "task-3", "r3": "task-4"}  # what is held, no more
    again, events = fleet.submit("Door", now=10.0, request_id="r0")  # retried, long ended
    assert events == [] and again == ended[0]
    with pytest.raises(FleetError, match="request_id 'r0' was used for task 'task-1' with "
                                         "another query") as err:  # compared as read back
        fleet.submit({"symbol": "Door"}, now=10.0, request_id="r0")
    assert err.value.code == "conflict"
    with pytest.raises(FleetError, match="cannot cancel"):
        fleet.cancel("task-1", now=11.0)
    for unknown_id in ("task-6", "task-0", "task-01", "Door"):
        with pytest.raises(FleetError) as err:
            fleet.task(unknown_id)
        assert err.value.code == "not_found"
    # a replay of the whole log leaves the same fleet, bound and all
    copy = Fleet(paper, keep_finished=2, load_task=from_log, find_request=from_requests)
    for event in log:
        copy.apply(event)
    assert list(copy.tasks) == list(fleet.tasks) and copy.by_request == fleet.by_request
    # without find_request the request ids are all held, so a late retry is still safe
    holds_all = Fleet(paper, keep_finished=2, load_task=from_log)
    for event in log:
        holds_all.apply(event)
    assert list(holds_all.by_request) == ["r0", "r1", "r2", "r3"]
    assert holds_all.submit("Door", now=12.0, request_id="r1")[0].id == "task-2"
    assert [copy.task(t) for t in ("task-1", "task-5")] == \
        [fleet.task(t) for t in ("task-1", "task-5")]


def test_another_allocator_decides_through_the_same_state_machine(paper):
    fleet = Fleet(paper, planner=None)
    log = []
    for name in PAPER_ROBOTS:
        log += fleet.register_robot(name, PAPER_ROBOTS[name], now=0.0)
    door, events = fleet.submit("Door", now=1.0)
    assert door.status == "queued" and [e.type for e in events] == ["task_submitted"]
    log += events
    events = fleet.assign(door.id, ["Robot #1"], now=2.0, reason="auction won")
    log += events
    assert [(e.type, e.reason) for e in events] == [("task_dispatched", "auction won")]
    expected = {r["robot"]: r["coverage"] for r in paper.allocate("Door").ranking}
    assert door.assigned_to == ["Robot #1"] and door.coverage == expected["Robot #1"]
    assert fleet.robots["Robot #1"].task == door.id
    pair, events = fleet.submit({"requires": ["Arm", "Aquatic"]}, now=3.0)
    log += events
    log += fleet.assign(pair.id, ["Robot #2", "Robot #3"], now=3.0)
    assert pair.coverage == 1.0 and pair.missing == []
    for robots, code in ((["Robot #1"], "conflict"), (["Robot #9"], "not_found"),
                         ([], "invalid_input"), (["Robot #2", "Robot #2"], "invalid_input")):
        later, events = fleet.submit("Stairs", now=4.0)
        log += events
        with pytest.raises(FleetError) as err:
            fleet.assign(later.id, robots, now=4.0)
        assert err.value.code == code
    with pytest.raises(FleetError, match="cannot be assigned"):
        fleet.assign(door.id, ["Robot #1"], now=5.0)  # already out
    early, events = fleet.submit("Stairs", now=4.0, earliest_start=100.0)
    log += events
    with pytest.raises(FleetError, match="earliest start"):
        fleet.assign(early.id, ["Robot #3"], now=5.0)
    log += fleet.complete(door.id, now=6.0)  # frees Robot #1; the queue waits for a decision
    assert fleet.robots["Robot #1"].task is None
    assert [t.status for t in fleet.tasks.values() if t.query.to_dict() == {"task": "Stairs"}
            ] == ["queued"] * 5
    log += fleet.report("Robot #2", now=7.0, status="offline")
    assert pair.status == "queued" and pair.assigned_to == []  # back, not re-sent
    copy = replayed(paper, log)
    assert copy.tasks == fleet.tasks


def test_tasks_asking_the_same_share_one_allocation_until_the_fleet_changes(paper,
                                                                           monkeypatch):
    fleet, _ = online(paper)
    asked = []
    real = SOCM.allocate
    monkeypatch.setattr(SOCM, "allocate",
                        lambda self, query, **kw: asked.append(self) or real(self, query, **kw))
    first = [fleet.submit("Door", now=now)[0] for now in (1.0, 2.0, 3.0)]
    assert len(asked) == 1  # three tasks, one question to the map
    live = asked[0]
    # the fleet changes: the Doors waiting are asked about anew, of the new fleet, once
    fleet.report("Robot #3", 4.0, capabilities=["Ultrasonic", "Fast"])
    for now in (5.0, 6.0):
        fleet.submit("Door", now=now)
    fleet.complete(first[0].id, now=7.0)
    assert len(asked) == 2 and asked[1] is not live and asked[1] is fleet.live_model()


def test_a_cue_task_is_refused_only_for_what_its_task_likely_needs():
    """The Rover does Deliver in full; a cue for it recalls small shares of other
    tasks' features (Aerial, Tracked) that no robot must have to be sent."""
    field = SOCM(random_state=0).fit("field")
    fleet = Fleet(field)
    for robot in field.scenario_.robots:
        fleet.register_robot(robot.name, robot.capabilities, now=0.0)
    cue = {"cue": ["Gripper", "GPS", "Payload >10kg"]}
    assert {"Aerial", "Tracked"} <= field.allocate(cue).requirements.keys()
    task, _ = fleet.submit(cue, now=1.0, policy="refuse")
    assert (task.status, task.assigned_to, task.missing) == ("dispatched", ["Rover"], [])
    assert task.coverage == pytest.approx(field.allocate(cue).coverage)  # of the completion


# -- vehicles on a VDA 5050 network, and what robots can do ---------------------------------
def test_a_vehicle_binding_is_kept_checked_and_held_by_one_robot(paper):
    fleet, _ = online(paper, names=["Robot #1"])
    events = fleet.register_robot("AGV 7", ["Land"], now=1.0,
                                  vda={"manufacturer": "KIT", "serialNumber": "0007"})
    assert events[0].data["vda"] == {"manufacturer": "KIT", "serialNumber": "0007"}
    assert fleet.robots["AGV 7"].vda == {"manufacturer": "KIT", "serialNumber": "0007"}
    assert fleet.by_vda({"manufacturer": "KIT", "serialNumber": "0007"}) == "AGV 7"
    assert fleet.by_vda({"manufacturer": "KIT", "serialNumber": "0008"}) is None
    with pytest.raises(FleetError, match="AGV 7") as taken:
        fleet.register_robot("AGV 8", ["Land"], now=2.0,
                             vda={"manufacturer": "KIT", "serialNumber": "0007"})
    assert taken.value.code == "conflict"
    for bad, where in (({"manufacturer": "K/T", "serialNumber": "1"}, "manufacturer"),
                       ({"manufacturer": "KIT"}, "serialNumber"),
                       ({"manufacturer": "KIT", "serialNumber": "1", "x": 1}, "x")):
        with pytest.raises(InputError) as caught:
            fleet.register_robot("AGV 9", ["Land"], now=2.0, vda=bad)
        assert caught.value.code == "invalid_input" and caught.value.loc == ("vda", where)
    assert replayed(paper, fleet_events(fleet, paper)).robots["AGV 7"].vda == \
        {"manufacturer": "KIT", "serialNumber": "0007"}
    fleet.remove_robot("AGV 7", now=3.0)  # (the index of vehicles follows the robots)
    assert fleet.by_vda({"manufacturer": "KIT", "serialNumber": "0007"}) is None
    fleet.register_robot("AGV 8", ["Land"], now=4.0,
                         vda={"manufacturer": "KIT", "serialNumber": "0007"})
    assert fleet.by_vda({"manufacturer": "KIT", "serialNumber": "0007"}) == "AGV 8"


def fleet_events(fleet, paper):
    """The events that build ``fleet``'s robots again (for a replay)."""
    copy, events = Fleet(paper), []
    for robot in fleet.robots.values():
        events += copy.register_robot(robot.name, robot.capabilities, 0.0, vda=robot.vda)
    return events


def test_a_robot_that_lists_its_actions_takes_only_tasks_of_those(paper):
    fleet, _ = online(paper)
    fleet.report("Robot #2", now=1.0, actions=["pick", "drop"])
    door, _ = fleet.submit("Door", now=2.0)  # Robot #2's by the map, but Door is a noop
    assert door.assigned_to != ["Robot #2"] and door.status == "dispatched"
    why = {r["robot"]: r.get("reason") for r in door.ranking}
    assert why["Robot #2"] == "does not list action noop" and why[door.assigned_to[0]] is None
    picked, _ = fleet.submit("Door", now=3.0, action={"actionType": "pick"})
    assert picked.assigned_to == ["Robot #2"]
    assert picked.action == {"actionType": "pick", "blockingType": "HARD",
                             "actionParameters": []}
    # robots that list no actions may do any; once every robot lists its own, a task
    # nobody lists the action of waits, and under refuse fails at once
    odd, _ = fleet.submit({"requires": ["Camera"]}, now=4.0, action={"actionType": "weld"})
    assert odd.status == "queued"  # for Robot #1 (Camera, lists no actions), busy
    for name in ("Robot #1", "Robot #3"):
        fleet.report(name, now=4.5, actions=["pick"])
    refused, _ = fleet.submit({"requires": ["Camera"]}, now=5.0, policy="refuse",
                              action={"actionType": "weld"})
    assert refused.status == "failed" and refused.reason == \
        "no robot of the fleet lists action weld"
    # a robot that stops listing its task's action gives the task back
    events = fleet.report("Robot #2", now=6.0, actions=["drop"])
    assert [e.type for e in events][:2] == ["robot_reported", "task_requeued"]
    assert "no longer lists action pick" in events[1].reason
    with pytest.raises(InputError) as caught:
        fleet.report("Robot #1", now=7.0, actions="pick")
    assert caught.value.loc == ("actions",)


def test_a_learned_task_brings_its_own_action(paper):
    data = paper.scenario_.to_data()
    data["tasks"][0]["action"] = {"actionType": "openDoor", "blockingType": "SOFT",
                                  "actionParameters": [{"key": "door", "value": "D1"}]}
    model = SOCM(random_state=0).fit(Scenario.model_validate(data))
    fleet, _ = online(model)
    task_id = data["tasks"][0]["id"]
    learned, _ = fleet.submit(task_id, now=1.0)
    assert learned.action == data["tasks"][0]["action"]
    assert learned.action_type == "openDoor"
    by_symbol, _ = fleet.submit({"symbol": task_id}, now=2.0)
    assert by_symbol.action_type == "openDoor"
    assert fleet.submit({"requires": ["Camera"]}, now=3.0)[0].action is None
    with pytest.raises(InputError) as caught:
        fleet.submit(task_id, now=4.0, action={"actionType": "x", "blockingType": "HALF"})
    assert caught.value.loc == ("action", "blockingType")


def test_a_vehicle_stays_working_after_a_cancel_until_it_says_it_stopped(paper):
    fleet, _ = online(paper, names=["Robot #1"])
    fleet.register_robot("AGV 1", PAPER_ROBOTS["Robot #2"], now=0.0,
                         vda={"manufacturer": "KIT", "serialNumber": "1"})
    door, _ = fleet.submit("Door", now=1.0)
    assert door.assigned_to == ["AGV 1"]
    events = fleet.cancel(door.id, now=2.0, by="operator")
    assert [(e.type, e.robot) for e in events] == [("task_canceled", None),
                                                   ("robot_reported", "AGV 1")]
    assert fleet.robots["AGV 1"].status == "working" and "until its vehicle" in events[1].reason
    second, _ = fleet.submit("Door", now=3.0)
    assert second.assigned_to != ["AGV 1"]  # not while it may still be moving
    fleet.report("AGV 1", now=4.0, status="idle")  # its transport: the vehicle stopped
    assert fleet.robots["AGV 1"].task is None or fleet.robots["AGV 1"].task == second.id


def test_a_robot_that_rejects_its_task_is_not_given_it_again(paper):
    fleet, _ = online(paper)
    door, _ = fleet.submit("Door", now=1.0)
    assert door.assigned_to == ["Robot #2"]
    events = fleet.reject(door.id, "Robot #2", now=2.0, reason="vehicle KIT/1 rejected it")
    assert events[0].type == "task_requeued" and events[0].data == {"refused_by": "Robot #2"}
    assert door.refused_by == ["Robot #2"] and door.assigned_to not in ([], ["Robot #2"])
    ranking = {r["robot"] for r in door.ranking}
    assert "Robot #2" in ranking  # the map still ranks it; it is only not asked again
    with pytest.raises(FleetError):
        fleet.reject(door.id, "Robot #2", now=3.0, reason="again")
    assert replayed(paper, fleet_events(fleet, paper)).robots.keys() == fleet.robots.keys()


def test_what_an_operator_reads_of_a_robot(paper):
    """``RobotState.state``: working while it holds a task, stale while silent (and once
    taken offline for it), offline and error as reported, never offline and stale."""
    fleet, _ = online(paper)
    door, _ = fleet.submit("Door", now=1.0)
    timeout = fleet.heartbeat_timeout
    states = {n: r.state(1.0, timeout) for n, r in fleet.robots.items()}
    assert states == {"Robot #1": "idle", "Robot #2": "working", "Robot #3": "idle"}
    fleet.report("Robot #3", 2.0, status="error")
    assert fleet.robots["Robot #3"].state(2.0, timeout) == "error"
    late = 1.0 + timeout + 1
    assert fleet.robots["Robot #1"].state(late, timeout) == "stale"  # silent, not swept
    fleet.sweep(late)  # taken offline for its silence: it reads stale still
    assert (fleet.robots["Robot #1"].status, fleet.robots["Robot #1"].state(late, timeout)) \
        == ("offline", "stale")
    fleet.report("Robot #1", late, status="offline")  # it says so itself: offline
    assert fleet.robots["Robot #1"].state(late + timeout + 5, timeout) == "offline"
