"""The VDA 5050 transport on a real store, without a broker: what it makes of each inbound
message (hostile ones too) and what it publishes (checked against the official schemas
of the version it speaks)."""

from __future__ import annotations

import asyncio
import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from jsonschema import Draft202012Validator, FormatChecker
from service_helpers import Clock

from socm.service import FleetStore
from socm.service.vda.capabilities import CapabilityRules
from socm.service.vda.transport import DROPS, VdaConfig, VdaTransport

SCHEMAS = Path(__file__).parent / "schemas"
PAPER = {"Robot #1": ["Infrared", "Camera", "Pan-tilt", "Battery >3h", "Land"],
         "Robot #2": ["Ultrasonic", "Camera", "Arm", "Mobile", "Land"],
         "Robot #3": ["Ultrasonic", "Deploy O2", "Fast", "Aquatic"]}
STAMP = "2026-12-18T10:00:00.000Z"


class Broker:
    """What a transport publishes, and the topics it was published on."""

    def __init__(self):
        self.sent: list[tuple[str, dict[str, Any]]] = []

    async def publish(self, topic: str, payload: bytes, qos: int = 0) -> None:
        self.sent.append((topic, json.loads(payload)))

    def of(self, topic_end: str) -> list[dict[str, Any]]:
        return [body for topic, body in self.sent if topic.endswith(topic_end)]


@pytest.fixture(params=["2.0.0", "2.1.0"])
def vda(request, tmp_path, paper_file):
    """A store with the paper's robots as three vehicles, and its transport."""
    clock = Clock()
    store = FleetStore(f"sqlite:///{tmp_path / 'fleet.db'}", clock=clock)
    store.open(paper_file.read_bytes())

    def setup(fleet, now):
        events = []
        for i, name in enumerate(PAPER):
            events += fleet.remove_robot(name, now)
            events += fleet.register_robot(name, PAPER[name], now, status="offline",
                                           vda={"manufacturer": "acme",
                                                "serialNumber": f"agv{i + 1}"})
        return None, events

    store.write(setup)
    transport = VdaTransport(store, VdaConfig("127.0.0.1", version=request.param), clock=clock)
    transport._client = Broker()
    yield transport
    store.close()


def message(kind: str, serial: str, header: int, version: str, **body) -> bytes:
    return json.dumps({"headerId": header, "timestamp": STAMP, "version": version,
                       "manufacturer": "acme", "serialNumber": serial, **body}).encode()


def state(serial: str, header: int, version: str, **given) -> bytes:
    body = {"orderId": "", "orderUpdateId": 0, "lastNodeId": "dock", "lastNodeSequenceId": 0,
            "driving": False, "operatingMode": "AUTOMATIC", "nodeStates": [],
            "edgeStates": [], "actionStates": [], "errors": [],
            "batteryState": {"batteryCharge": 90.0, "charging": False},
            "safetyState": {"eStop": "NONE", "fieldViolation": False},
            "agvPosition": {"x": 1.0, "y": 2.0, "theta": 0.0, "mapId": "hall",
                            "positionInitialized": True}, **given}
    return message("state", serial, header, version, **body)


def run(coroutine):
    return asyncio.run(coroutine)


def submit(store, query, **kw):
    """A task submitted and committed, as ``POST /tasks`` does."""
    return store.write(lambda fleet, now: fleet.submit(query, now, **kw))


def schema_check(kind: str, version: str, body: dict) -> list[str]:
    path = SCHEMAS / version / f"{kind}.schema"
    validator = Draft202012Validator(json.loads(path.read_text()),
                                     format_checker=FormatChecker())
    return [e.message for e in validator.iter_errors(body)]


def topic(serial: str, kind: str) -> str:
    return f"uagv/v2/acme/{serial}/{kind}"


def test_a_vehicle_does_a_task_end_to_end_in_messages(vda):
    version, store, broker = vda.config.version, vda.store, vda._client
    run(vda.handle(topic("agv2", "connection"), message(
        "connection", "agv2", 0, version, connectionState="ONLINE")))
    assert [a["actionType"] for a in broker.of("instantActions")[0]["actions"]] == \
        ["factsheetRequest"]
    run(vda.handle(topic("agv2", "state"), state("agv2", 0, version)))
    robot = store.fleet.robots["Robot #2"]
    assert (robot.status, robot.battery, robot.location) == ("idle", 0.9,
                                                             {"x": 1.0, "y": 2.0})
    door = submit(store, "Door")
    assert door.assigned_to == ["Robot #2"]
    for event in store.events_after(0):
        run(vda.on_event(event))
    order = broker.of("order")[-1]
    assert schema_check("order", version, order) == []
    assert (order["orderId"], order["headerId"], order["version"]) == (door.id, 0, version)
    assert order["nodes"][0]["nodeId"] == "dock"  # where the vehicle said it last was
    for instant in broker.of("instantActions"):
        assert schema_check("instantActions", version, instant) == []
    action = order["nodes"][-1]["actions"][0]
    running = {"actionId": action["actionId"], "actionType": "noop", "actionStatus": "RUNNING"}
    run(vda.handle(topic("agv2", "state"), state("agv2", 1, version, orderId=door.id,
                                                 actionStates=[running])))
    assert store.fleet.tasks[door.id].status == "underway"
    done = {**running, "actionStatus": "FINISHED", "resultDescription": "done"}
    run(vda.handle(topic("agv2", "state"), state("agv2", 2, version, orderId=door.id,
                                                 actionStates=[done])))
    task = store.fleet.tasks[door.id]
    assert task.status == "completed" and task.reason == "completed by vehicle acme/agv2"


def test_a_vehicle_repeating_running_takes_no_write(vda, monkeypatch):
    """Each of a working vehicle's states says RUNNING again: only the first changes the
    task (underway), and the others take no write transaction."""
    version, store, broker = vda.config.version, vda.store, vda._client
    run(vda.handle(topic("agv2", "state"), state("agv2", 0, version)))
    door = submit(store, "Door")
    for event in store.events_after(0):
        run(vda.on_event(event))
    action = broker.of("order")[-1]["nodes"][-1]["actions"][0]
    running = {"actionId": action["actionId"], "actionType": "noop", "actionStatus": "RUNNING"}
    writes = []
    real = store.write_many
    monkeypatch.setattr(store, "write_many",
                        lambda *a, **k: writes.append(1) or real(*a, **k))
    for header in range(1, 11):
        run(vda.handle(topic("agv2", "state"), state("agv2", header, version,
                                                     orderId=door.id,
                                                     actionStates=[running])))
    assert store.fleet.tasks[door.id].status == "underway" and len(writes) == 1


def test_a_team_gets_one_order_per_member_and_is_done_when_all_finished(vda):
    version, store, broker = vda.config.version, vda.store, vda._client
    for i, serial in enumerate(("agv1", "agv2", "agv3")):
        run(vda.handle(topic(serial, "state"), state(serial, i, version)))
    team = submit(store, {"requires": ["Arm", "Aquatic"]}, policy="coalition")
    assert sorted(team.assigned_to) == ["Robot #2", "Robot #3"]
    for event in store.events_after(0):
        run(vda.on_event(event))
    orders = {t.split("/")[3]: body for t, body in broker.sent if t.endswith("/order")}
    assert sorted(orders) == ["agv2", "agv3"]  # one each, both naming the task
    assert {o["orderId"] for o in orders.values()} == {team.id}
    for n, (serial, order) in enumerate(sorted(orders.items())):
        assert schema_check("order", version, order) == []
        action = order["nodes"][-1]["actions"][0]
        done = {"actionId": action["actionId"], "actionType": action["actionType"],
                "actionStatus": "FINISHED"}
        run(vda.handle(topic(serial, "state"), state(serial, 10, version, orderId=team.id,
                                                     actionStates=[done])))
        # completed once the last member finished, not before
        assert (store.fleet.tasks[team.id].status == "completed") == (n == 1)
    assert store.fleet.tasks[team.id].reason == "completed by vehicle acme/agv3"


def test_a_last_will_takes_the_task_to_another_robot_at_once(vda):
    version, store = vda.config.version, vda.store
    for i, serial in enumerate(("agv1", "agv2", "agv3")):
        run(vda.handle(topic(serial, "state"), state(serial, i, version)))
    door = submit(store, "Door")
    assert door.assigned_to == ["Robot #2"]
    run(vda.handle(topic("agv2", "connection"), message(
        "connection", "agv2", 5, version, connectionState="CONNECTIONBROKEN")))
    task = store.fleet.tasks[door.id]
    assert store.fleet.robots["Robot #2"].status == "offline"
    assert task.status == "dispatched" and task.assigned_to != ["Robot #2"]
    assert "Robot #2" in next(e["reason"] for e in store.events_after(0)
                              if e["type"] == "task_requeued")


def test_a_cancel_is_a_cancel_order_and_the_vehicle_is_free_once_it_stopped(vda):
    version, store, broker = vda.config.version, vda.store, vda._client
    run(vda.handle(topic("agv2", "state"), state("agv2", 0, version)))
    door = submit(store, "Door")
    for event in store.events_after(0):
        run(vda.on_event(event))
    seq = store.events_after(0)[-1]["seq"]
    store.write(lambda fleet, now: (None, fleet.cancel(door.id, now, by="operator")))
    for event in store.events_after(seq):
        run(vda.on_event(event))
    cancel = broker.of("instantActions")[-1]["actions"][0]
    assert cancel["actionType"] == "cancelOrder"
    assert schema_check("instantActions", version, broker.of("instantActions")[-1]) == []
    assert store.fleet.robots["Robot #2"].status == "working"
    running = {"actionId": cancel["actionId"], "actionType": "cancelOrder",
               "actionStatus": "RUNNING"}
    run(vda.handle(topic("agv2", "state"), state("agv2", 1, version, orderId=door.id,
                                                 actionStates=[running])))
    assert store.fleet.robots["Robot #2"].status == "working"  # still stopping
    stopped = {**running, "actionStatus": "FINISHED"}
    run(vda.handle(topic("agv2", "state"), state("agv2", 2, version, orderId=door.id,
                                                 actionStates=[stopped])))
    assert store.fleet.robots["Robot #2"].status == "idle"


def test_a_factsheet_s_actions_keep_a_vehicle_off_tasks_it_cannot_do(vda):
    version, store = vda.config.version, vda.store
    for i, serial in enumerate(("agv1", "agv2", "agv3")):
        run(vda.handle(topic(serial, "state"), state(serial, i, version)))
    sheet = message("factsheet", "agv2", 0, version, **_factsheet(["pick", "drop"]))
    run(vda.handle(topic("agv2", "factsheet"), sheet, retained=True))
    assert store.fleet.robots["Robot #2"].actions == ("pick", "drop")
    door = submit(store, "Door")
    assert door.assigned_to != ["Robot #2"]
    assert {r["robot"]: r.get("reason") for r in door.ranking}["Robot #2"] == \
        "does not list action noop"


def _factsheet(actions: list[str]) -> dict[str, Any]:
    return {"typeSpecification": {"seriesName": "virtual", "agvKinematic": "DIFF",
                                  "agvClass": "CARRIER", "maxLoadMass": 100,
                                  "localizationTypes": ["NATURAL"],
                                  "navigationTypes": ["AUTONOMOUS"]},
            "physicalParameters": {"speedMin": 0.1, "speedMax": 2, "accelerationMax": 1,
                                   "decelerationMax": 1, "heightMin": 0.5, "heightMax": 1,
                                   "width": 1, "length": 1},
            "protocolLimits": {"maxStringLens": {}, "maxArrayLens": {}, "timing": {
                "minOrderInterval": 1, "minStateInterval": 1}},
            "protocolFeatures": {"optionalParameters": [], "agvActions": [
                {"actionType": a, "actionScopes": ["NODE"]} for a in actions]},
            "agvGeometry": {}, "loadSpecification": {}}


def _connection(serial: str, header: int, version: str, said: str = "ONLINE") -> bytes:
    return message("connection", serial, header, version, connectionState=said)


def _hostile(version: str) -> dict[str, tuple[str, bytes]]:
    """Each bad inbound case: where it arrives, and what."""
    good = json.loads(state("agv2", 6, version))
    sheet = {"headerId": 1, "timestamp": STAMP, "version": version, "manufacturer": "acme",
             "serialNumber": "agv2", **_factsheet(["noop"])}
    return {
        "not json": (topic("agv2", "state"), b"{nope"),
        "a list": (topic("agv2", "state"), b"[1, 2]"),
        "not UTF-8": (topic("agv2", "state"), b'{"headerId": "\xff\xfe"}'),
        "no lastNodeId": (topic("agv2", "state"), json.dumps(
            {k: v for k, v in good.items() if k != "lastNodeId"}).encode()),
        "battery a string": (topic("agv2", "state"), json.dumps(
            {**good, "batteryState": {"batteryCharge": "full", "charging": False}}).encode()),
        "too large": (topic("agv2", "state"), json.dumps(
            {**good, "pad": "x" * 300_000}).encode()),
        "another serial": (topic("agv2", "state"), state("agv1", 6, version)),
        "header back": (topic("agv2", "state"), state(
            "agv2", 4, version, batteryState={"batteryCharge": 10.0, "charging": False})),
        "wrong version": (topic("agv2", "state"), json.dumps(
            {**good, "version": "1.1.0"}).encode()),
        "unknown topic": ("uagv/v2/acme/agv2/whatever", state("agv2", 6, version)),
        "unknown vehicle": ("uagv/v2/acme/agv9/state", state("agv9", 6, version)),
        "connection unknown state": (topic("agv2", "connection"),
                                     _connection("agv2", 3, version, "GONE")),
        "connection of another": (topic("agv2", "connection"),
                                  _connection("agv1", 3, version, "OFFLINE")),
        "connection too large": (topic("agv2", "connection"), json.dumps(
            {**json.loads(_connection("agv2", 3, version, "OFFLINE")),
             "pad": "x" * 300_000}).encode()),
        "factsheet without its type": (topic("agv2", "factsheet"), json.dumps(
            {k: v for k, v in sheet.items() if k != "typeSpecification"}).encode()),
        "factsheet of another": (topic("agv2", "factsheet"), json.dumps(
            {**sheet, "serialNumber": "agv1"}).encode()),
        "factsheet not json": (topic("agv2", "factsheet"), b"\x00\x01"),
        "factsheet empty": (topic("agv2", "factsheet"), b""),
        "too deep": (topic("agv2", "state"), json.dumps(
            {**good, "errors": [{"errorType": "x", "errorLevel": "WARNING",
                                 "errorReferences": json.loads("[" * 40 + "]" * 40)}]}).encode()),
    }


HOSTILE = [
    ("not json", "malformed_json"), ("a list", "not_an_object"),
    ("not UTF-8", "malformed_json"), ("no lastNodeId", "invalid_message"),
    ("battery a string", "invalid_message"), ("too large", "too_large"),
    ("another serial", "wrong_vehicle"), ("header back", "header_backwards"),
    ("wrong version", "wrong_version"), ("unknown topic", "wrong_topic"),
    ("unknown vehicle", "unknown_vehicle"),
    ("connection unknown state", "invalid_message"),
    ("connection of another", "wrong_vehicle"), ("connection too large", "too_large"),
    ("factsheet without its type", "invalid_message"),
    ("factsheet of another", "wrong_vehicle"), ("factsheet not json", "malformed_json"),
    ("factsheet empty", "empty"), ("too deep", "too_deep"),
]


@pytest.mark.parametrize(("case", "code"), HOSTILE, ids=[c for c, _ in HOSTILE])
def test_a_bad_message_is_dropped_and_counted_and_changes_nothing(vda, case, code):
    store = vda.store
    run(vda.handle(topic("agv2", "state"), state("agv2", 5, vda.config.version)))
    before = (store.fleet.applied, len(store.events_after(0)), vda.snapshot()["vehicles"],
              dict(store.fleet.robots["Robot #2"].__dict__))
    where, payload = _hostile(vda.config.version)[case]
    run(vda.handle(where, payload))
    assert vda.dropped == {code: 1}
    # nothing changed: not the fleet, its log, the robot, nor what the session knows
    if code != "unknown_vehicle":
        assert vda.snapshot()["vehicles"] == before[2]
    assert (store.fleet.applied, len(store.events_after(0))) == before[:2]
    assert dict(store.fleet.robots["Robot #2"].__dict__) == before[3]
    assert store.fleet.robots["Robot #2"].battery == 0.9


def test_the_hostile_table_covers_every_drop_code():
    assert {code for _, code in HOSTILE} == set(DROPS)


def test_an_unknown_vehicle_is_listed_unbound_and_gets_no_work(vda):
    version, store = vda.config.version, vda.store
    payload = json.dumps({**json.loads(state("x9", 0, version)), "manufacturer": "other"})
    run(vda.handle("uagv/v2/other/x9/state", payload.encode()))
    seen = vda.snapshot()["vehicles"]
    assert [(v["manufacturer"], v["serialNumber"], v["robot"]) for v in seen] == [
        ("other", "x9", None)]
    assert "other x9" not in store.fleet.robots and vda.dropped == {"unknown_vehicle": 1}
    assert vda._client.sent == []  # not even asked for its factsheet: of no use


def test_rules_onboard_an_unknown_vehicle_from_its_factsheet(vda):
    version, store, broker = vda.config.version, vda.store, vda._client
    features = list(store.fleet.feature_names)
    vda.config = replace(vda.config, rules=CapabilityRules.parse({"rules": [
        {"when": {"actionType": "pick"}, "give": ["Arm", "Camera"]},
        {"when": {"navigationType": "AUTONOMOUS"}, "give": ["Mobile", "Land"]}]}, features))
    run(vda.handle(topic("agv9", "state"), state("agv9", 0, version)))
    assert [a["actionType"] for a in broker.of("instantActions")[-1]["actions"]] == \
        ["factsheetRequest"]
    assert vda.dropped == {"unknown_vehicle": 1}  # (a robot once its factsheet came)
    sheet = _factsheet(["pick", "noop"])
    sheet["typeSpecification"]["navigationTypes"] = ["AUTONOMOUS"]
    run(vda.handle(topic("agv9", "factsheet"), message("factsheet", "agv9", 0, version,
                                                       **sheet)))
    robot = store.fleet.robots["acme agv9"]
    assert robot.vda == {"manufacturer": "acme", "serialNumber": "agv9"}
    assert sorted(robot.capabilities) == ["Arm", "Camera", "Land", "Mobile"]
    # its last state applied at once: it is there, and it can be given work
    assert (robot.status, robot.location, robot.actions) == (
        "idle", {"x": 1.0, "y": 2.0}, ("pick", "noop"))


def test_a_vehicle_s_moves_and_battery_are_current_state_and_a_tenth_of_charge_an_event(vda):
    """Where a vehicle is and its battery are the robot's current state at every state
    message, exact, with no event; its battery crossing a tenth of a full charge is."""
    version, store = vda.config.version, vda.store

    def at(header: int, x: float, driving: bool, charge: float = 85.0) -> bytes:
        return state("agv2", header, version, driving=driving,
                     batteryState={"batteryCharge": charge, "charging": False},
                     agvPosition={"x": x, "y": 2.0, "theta": 0.0, "mapId": "hall",
                                  "positionInitialized": True})

    run(vda.handle(topic("agv2", "state"), at(0, 1.0, False)))
    before = len(store.events_after(0))
    for i in range(1, 40):  # 1 cm a state, the battery draining by 0.1 %
        run(vda.handle(topic("agv2", "state"), at(i, 1.0 + i / 100, True, 85.0 - i / 10)))
        robot = store.fleet.robots["Robot #2"]
        assert (robot.location, robot.battery) == ({"x": 1.0 + i / 100, "y": 2.0},
                                                   (85.0 - i / 10) / 100)
    assert store.events_after(0)[before:] == []  # 39 cm and 3.9 %: no event
    run(vda.handle(topic("agv2", "state"), at(40, 1.6, True, 79.9)))  # below 80 %: one
    [event] = store.events_after(0)[before:]
    assert event["data"] == {"battery": 0.799, "location": {"x": 1.6, "y": 2.0}}


def test_a_burst_of_queued_messages_lets_other_tasks_run_between_them(vda):
    """Messages already queued come out of the client without a pause: the transport
    yields after each, so an order waiting to go out (or a request) is not held
    behind a whole burst of states."""
    version = vda.config.version

    class Message:
        def __init__(self, header: int):
            self.topic = topic("agv2", "state")
            self.payload = state("agv2", header, version)

    class Client:
        def __init__(self, burst: int):
            self.queue: asyncio.Queue = asyncio.Queue()
            for header in range(burst):
                self.queue.put_nowait(Message(header))

        @property
        async def messages(self):
            while True:
                yield await self.queue.get()

    async def scenario() -> int:
        client = Client(50)
        inbound = asyncio.create_task(vda._inbound(client))
        await asyncio.sleep(0)  # the transport takes the first message
        handled = vda.received  # what it had handled when this task ran again
        while not client.queue.empty():
            await asyncio.sleep(0)
        inbound.cancel()
        return handled

    handled = run(scenario())
    assert 1 <= handled <= 2 and vda.received == 50
