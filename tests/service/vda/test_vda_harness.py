"""The VDA 5050 harness works: virtual AGVs (vda-5050-lib) on a throw-away Mosquitto,
driven by a tiny master control written here, raw JSON per VDA 5050 2.0.0.

These tests also show the wire format socm's master control must speak: topics
``uagv/v2/MANUFACTURER/SERIAL/{order,instantActions}`` in, ``.../{connection,state,
visualization,factsheet}`` out; every message with its header (a headerId per topic
and sender, an ISO 8601 UTC timestamp, version "2.0.0", manufacturer, serialNumber).
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from datetime import UTC, datetime
from typing import Any

import pytest

pytestmark = [pytest.mark.mqtt, pytest.mark.slow, pytest.mark.anyio]

ISO_UTC = re.compile(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(\.\d+)?(Z|\+00:00)$")


def topic(agv: dict[str, Any], name: str, interface: str = "uagv") -> str:
    return f"{interface}/v2/{agv['manufacturer']}/{agv['serialNumber']}/{name}"


def timestamp() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def node(node_id: str, seq: int, x: float, y: float, *actions: dict[str, Any],
         map_id: str = "floor1", released: bool = True) -> dict[str, Any]:
    return {"nodeId": node_id, "sequenceId": seq, "released": released,
            "nodePosition": {"x": x, "y": y, "mapId": map_id}, "actions": list(actions)}


def edge(edge_id: str, seq: int, start: str, end: str, *actions: dict[str, Any],
         released: bool = True) -> dict[str, Any]:
    return {"edgeId": edge_id, "sequenceId": seq, "released": released,
            "startNodeId": start, "endNodeId": end, "actions": list(actions)}


def action(action_id: str, action_type: str, blocking: str = "HARD",
           **parameters: Any) -> dict[str, Any]:
    out: dict[str, Any] = {"actionId": action_id, "actionType": action_type,
                           "blockingType": blocking}
    if parameters:
        out["actionParameters"] = [{"key": k, "value": v} for k, v in parameters.items()]
    return out


def action_state(state: dict[str, Any], action_id: str) -> dict[str, Any] | None:
    return next((s for s in state["actionStates"] if s["actionId"] == action_id), None)


def status(action_id: str, wanted: str):
    """A ``where`` for state messages: the action has status ``wanted``."""
    return lambda s: (action_state(s, action_id) or {}).get("actionStatus") == wanted


class Master:
    """A tiny master control: headers by hand, a headerId per topic and AGV."""

    def __init__(self, probe, interface: str = "uagv"):
        self.probe, self.interface = probe, interface
        self.header_ids: dict[str, int] = defaultdict(int)

    async def send(self, agv: dict[str, Any], name: str, body: dict[str, Any],
                   qos: int = 0) -> dict[str, Any]:
        t = topic(agv, name, self.interface)
        message = {"headerId": self.header_ids[t], "timestamp": timestamp(), "version": "2.0.0",
                   "manufacturer": agv["manufacturer"], "serialNumber": agv["serialNumber"],
                   **body}
        self.header_ids[t] += 1
        await self.probe.publish(t, message, qos=qos)
        return message

    async def order(self, agv, order_id: str, nodes, edges, update_id: int = 0, qos: int = 0):
        return await self.send(agv, "order", {"orderId": order_id, "orderUpdateId": update_id,
                                              "nodes": nodes, "edges": edges}, qos)

    async def instant(self, agv, *actions: dict[str, Any]):
        return await self.send(agv, "instantActions", {"instantActions": list(actions)})


@pytest.fixture
def three(agv):
    return [
        agv("a1", 0, 0, actions=["openDoor"]),
        agv("a2", 5, 0, actions=["openDoor", "climbStairs"], speed=1.0),
        agv("a3", 10, 2, manufacturer="acme",
            actions=[{"actionType": "scan", "actionScopes": ["node"], "durationSeconds": 0.5}],
            factsheet={"typeSpecification": {"seriesName": "scanner", "maxLoadMass": 0}}),
    ]


async def test_three_agvs_come_online_with_connection_state_and_visualization(
        start_agvs, mqtt_probe, three):
    async with mqtt_probe("uagv/v2/+/+/connection", "uagv/v2/+/+/state",
                          "uagv/v2/+/+/visualization") as live:
        start_agvs(three)
        for a in three:
            connection = (await live.wait_for(topic(a, "connection"))).payload
            assert connection["connectionState"] == "ONLINE"
            # headerId 0 went to the last will, built at connect (CONNECTIONBROKEN)
            assert connection["headerId"] == 1
            assert connection["version"] == "2.0.0"
            assert (connection["manufacturer"], connection["serialNumber"]) == (
                a["manufacturer"], a["serialNumber"])
            assert ISO_UTC.match(connection["timestamp"])

            message = await live.wait_for(topic(a, "state"))
            assert message.qos == 0 and not message.retain
            state = message.payload
            assert state["orderId"] == "" and state["orderUpdateId"] == 0
            assert state["lastNodeId"] == "" and state["lastNodeSequenceId"] == 0
            assert state["nodeStates"] == [] and state["edgeStates"] == []
            assert state["actionStates"] == [] and state["errors"] == []
            assert state["driving"] is False and state["operatingMode"] == "AUTOMATIC"
            position = state["agvPosition"]
            assert (position["x"], position["y"], position["mapId"]) == (
                a["position"]["x"], a["position"]["y"], "floor1")
            assert position["positionInitialized"] is True
            assert state["batteryState"]["batteryCharge"] == 100

            vis = (await live.wait_for(topic(a, "visualization"))).payload
            assert vis["agvPosition"]["x"] == a["position"]["x"]

    # connection is retained: a master control that comes later still sees ONLINE
    async with mqtt_probe("uagv/v2/+/+/connection") as late:
        for a in three:
            message = await late.wait_for(topic(a, "connection"))
            assert message.retain and message.payload["connectionState"] == "ONLINE"


async def test_state_is_published_at_the_state_interval_without_changes(
        start_agvs, mqtt_probe, agv):
    a = agv("a1")
    async with mqtt_probe(topic(a, "state")) as probe:
        start_agvs([a], state_interval=0.3, visualization_interval=0)
        first = await probe.wait_for(topic(a, "state"))
        third = await probe.wait_for(topic(a, "state"), lambda s: s["headerId"] == 2)
    assert first.payload["headerId"] == 0
    waited = (datetime.fromisoformat(third.payload["timestamp"])
              - datetime.fromisoformat(first.payload["timestamp"])).total_seconds()
    assert 0.55 <= waited <= 3.0


async def test_a_factsheet_request_is_answered_with_a_retained_factsheet_of_its_actions(
        start_agvs, mqtt_probe, three):
    start_agvs(three)
    a2, a3 = three[1], three[2]
    async with mqtt_probe("uagv/v2/+/+/factsheet", "uagv/v2/+/+/state") as probe:
        master = Master(probe)
        await master.instant(a2, action("fs-2", "factsheetRequest"))
        await master.instant(a3, action("fs-3", "factsheetRequest"))
        f2 = (await probe.wait_for(topic(a2, "factsheet"))).payload
        f3 = (await probe.wait_for(topic(a3, "factsheet"))).payload
        await probe.wait_for(topic(a2, "state"), status("fs-2", "FINISHED"))

    assert f2["version"] == "2.0.0" and f2["serialNumber"] == "a2"
    assert f2["physicalParameters"]["speedMax"] == 1.0
    actions2 = {x["actionType"]: x for x in f2["protocolFeatures"]["agvActions"]}
    actions3 = {x["actionType"]: x for x in f3["protocolFeatures"]["agvActions"]}
    builtin = {"noop", "pick", "drop", "initPosition", "startPause", "stopPause",
               "startCharging", "stopCharging", "orderExecutionTime",
               "cancelOrder", "factsheetRequest", "stateRequest", "failingAction"}
    assert set(actions2) == builtin | {"openDoor", "climbStairs"}
    assert set(actions3) == builtin | {"scan"}
    assert actions2["openDoor"]["actionScopes"] == ["INSTANT", "NODE", "EDGE"]
    assert actions3["scan"]["actionScopes"] == ["NODE"]
    assert actions2["cancelOrder"]["actionScopes"] == ["INSTANT"]
    assert actions2["pick"]["actionScopes"] == ["NODE"]
    assert {"key": "durationSeconds", "valueDataType": "NUMBER", "isOptional": True} in \
        actions2["openDoor"]["actionParameters"]
    # agvs.json's factsheet is merged into the default one
    assert f3["typeSpecification"]["seriesName"] == "scanner"
    assert f3["typeSpecification"]["maxLoadMass"] == 0
    assert f3["typeSpecification"]["agvClass"] == "CARRIER"
    assert f2["typeSpecification"]["seriesName"] == "socm virtual AGV"

    async with mqtt_probe(topic(a2, "factsheet")) as late:
        message = await late.wait_for(topic(a2, "factsheet"))
        assert message.retain


async def test_an_order_of_two_nodes_an_edge_and_an_action_is_executed(
        start_agvs, mqtt_probe, agv):
    a = agv("a1", 0, 0, actions=["openDoor"], speed=2.0)
    start_agvs([a])
    async with mqtt_probe(topic(a, "state")) as probe:
        master = Master(probe)
        nodes = [node("n1", 0, 0, 0),
                 node("n2", 2, 2, 0, action("door-1", "openDoor", durationSeconds=0.6))]
        await master.order(a, "order-1", nodes, [edge("e1", 1, "n1", "n2")])

        accepted = await probe.wait_for(topic(a, "state"), lambda s: s["orderId"] == "order-1")
        assert accepted.payload["orderUpdateId"] == 0
        assert action_state(accepted.payload, "door-1")["actionStatus"] == "WAITING"
        at_n1 = await probe.wait_for(topic(a, "state"), lambda s: s["lastNodeId"] == "n1")
        assert at_n1.payload["lastNodeSequenceId"] == 0
        assert [n["nodeId"] for n in at_n1.payload["nodeStates"]] == ["n2"]
        assert [e["edgeId"] for e in at_n1.payload["edgeStates"]] == ["e1"]
        driving = await probe.wait_for(topic(a, "state"), lambda s: s["driving"])
        at_n2 = await probe.wait_for(topic(a, "state"), lambda s: s["lastNodeId"] == "n2")
        assert at_n2.payload["lastNodeSequenceId"] == 2
        running = await probe.wait_for(topic(a, "state"), status("door-1", "RUNNING"))
        finished = await probe.wait_for(topic(a, "state"), status("door-1", "FINISHED"))

    order = probe.messages.index
    assert order(accepted) <= order(at_n1) < order(driving) < order(at_n2) <= order(running) \
        < order(finished)
    done = finished.payload
    assert action_state(done, "door-1")["resultDescription"] == "openDoor finished"
    assert done["nodeStates"] == [] and done["edgeStates"] == []
    assert done["driving"] is False and done["errors"] == []
    assert math.isclose(done["agvPosition"]["x"], 2) and math.isclose(done["agvPosition"]["y"], 0)
    # the action ran about as long as asked (the adapter ticks at 5 Hz), by the AGV's clock
    ran = (datetime.fromisoformat(done["timestamp"])
           - datetime.fromisoformat(running.payload["timestamp"])).total_seconds()
    assert 0.55 <= ran <= 2.0  # (timestamps in whole milliseconds, ticks of 0.2 s)


@pytest.mark.parametrize("while_", ["driving", "an action runs"])
async def test_cancel_order_ends_the_running_order(start_agvs, mqtt_probe, agv, while_):
    a = agv("a1", 0, 0, actions=["openDoor"], speed=1.0)
    start_agvs([a])
    async with mqtt_probe(topic(a, "state")) as probe:
        master = Master(probe)
        if while_ == "driving":  # 20 m at 1 m/s
            nodes = [node("n1", 0, 0, 0), node("n2", 2, 20, 0, action("door-1", "openDoor"))]
        else:
            nodes = [node("n1", 0, 0, 0, action("door-1", "openDoor", durationSeconds=60)),
                     node("n2", 2, 20, 0)]
        await master.order(a, "order-1", nodes, [edge("e1", 1, "n1", "n2")])
        if while_ == "driving":
            await probe.wait_for(topic(a, "state"), lambda s: s["driving"])
        else:
            await probe.wait_for(topic(a, "state"), status("door-1", "RUNNING"))
        await master.instant(a, action("cancel-1", "cancelOrder"))
        running = await probe.wait_for(topic(a, "state"), status("cancel-1", "RUNNING"))
        done = (await probe.wait_for(topic(a, "state"), status("cancel-1", "FINISHED"))).payload

    assert running.payload["orderId"] == "order-1"
    assert done["orderId"] == "order-1"  # the canceled order keeps its id
    assert done["nodeStates"] == [] and done["edgeStates"] == []
    assert done["driving"] is False
    assert done["lastNodeId"] == "n1"
    assert done["agvPosition"]["x"] < 20
    door = action_state(done, "door-1")
    assert door["actionStatus"] == "FAILED"
    if while_ == "an action runs":
        assert door["resultDescription"] == "openDoor canceled"
        error = next(e for e in done["errors"] if e["errorType"] == "orderActionError")
        assert error["errorDescription"] == "openDoor canceled"


async def test_failing_action_ends_failed_with_its_reason(start_agvs, mqtt_probe, agv):
    a = agv("a1", 0, 0, speed=2.0)
    start_agvs([a])
    async with mqtt_probe(topic(a, "state")) as probe:
        master = Master(probe)
        await master.instant(a, action("f-1", "failingAction", reason="gripper jammed",
                                       durationSeconds=0.2))
        failed = (await probe.wait_for(topic(a, "state"), status("f-1", "FAILED"))).payload
        assert action_state(failed, "f-1")["resultDescription"] == "gripper jammed"
        error = next(e for e in failed["errors"] if e["errorType"] == "instantActionError")
        assert error["errorDescription"] == "gripper jammed"
        assert {"referenceKey": "actionId", "referenceValue": "f-1"} in error["errorReferences"]

        # in an order, the failed action is reported and the order goes on (the library's
        # AgvController does not abort an order for a failed action)
        nodes = [node("n1", 0, 0, 0, action("f-2", "failingAction")), node("n2", 2, 1, 0)]
        await master.order(a, "order-1", nodes, [edge("e1", 1, "n1", "n2")])
        failed = (await probe.wait_for(topic(a, "state"), status("f-2", "FAILED"))).payload
        assert action_state(failed, "f-2")["resultDescription"] == \
            "failingAction failed (as it always does)"
        assert any(e["errorType"] == "orderActionError" for e in failed["errors"])
        await probe.wait_for(topic(a, "state"), lambda s: s["lastNodeId"] == "n2")


@pytest.mark.parametrize(("how", "connection_state"),
                         [("kill", "CONNECTIONBROKEN"), ("terminate", "OFFLINE")])
async def test_the_connection_topic_tells_how_the_agvs_went(start_agvs, mqtt_probe, three, how,
                                                            connection_state):
    agvs = start_agvs(three)
    async with mqtt_probe("uagv/v2/+/+/connection") as probe:
        for a in three:
            await probe.wait_for(topic(a, "connection"),
                                 lambda c: c["connectionState"] == "ONLINE")
        since = probe.mark()
        if how == "kill":  # SIGKILL: the broker publishes each AGV's last will
            agvs.kill()
        else:  # SIGTERM: each AGV says OFFLINE, then disconnects
            assert agvs.terminate() == 0
            assert {f"offline {n}" for n in agvs.names} <= set(agvs.stdout)
        for a in three:
            gone = await probe.wait_for(topic(a, "connection"), since=since)
            assert gone.payload["connectionState"] == connection_state
            assert (gone.payload["manufacturer"], gone.payload["serialNumber"]) == (
                a["manufacturer"], a["serialNumber"])
            assert gone.payload["version"] == "2.0.0"
            if how == "kill":  # the will was made at connect: headerId 0, the connect time
                online = probe.received(topic(a, "connection"))[0].payload
                assert gone.payload["headerId"] == 0
                assert gone.payload["timestamp"] <= online["timestamp"]
    async with mqtt_probe("uagv/v2/+/+/connection") as late:  # and it is retained
        for a in three:
            message = await late.wait_for(topic(a, "connection"))
            assert message.retain and message.payload["connectionState"] == connection_state


def _schema_violation(order):
    order["nodes"][0]["sequenceId"] = "zero"


def _wrong_version(order):
    order["version"] = "2.0"


def _odd_first_sequence_id(order):
    order["nodes"][0]["sequenceId"] = 1
    order["edges"][0]["sequenceId"] = 2
    order["nodes"][1]["sequenceId"] = 3


def _unsupported_action(order):
    order["nodes"][1]["actions"] = [action("x-1", "climbStairs")]


def _first_node_elsewhere(order):
    order["nodes"][0]["nodePosition"]["x"] = 5.0


def _other_map(order):
    order["nodes"][0]["nodePosition"]["mapId"] = "floor2"


def _no_node_position(order):
    del order["nodes"][1]["nodePosition"]


def _no_edges(order):
    del order["edges"]


MALFORMED = [
    (_schema_violation, "validationError", "invalid order: TypeError: Invalid VDA 5050 Order"),
    (_wrong_version, "validationError", "Invalid VDA 5050 Version"),
    (_no_edges, "validationError", "invalid order"),
    (_odd_first_sequence_id, "validationError", "node with invalid sequenceId"),
    (_unsupported_action, "orderError", "order action is not executable: not supported"),
    (_first_node_elsewhere, "noRouteError", "first node of new order not within deviation range"),
    (_other_map, "noRouteError", "first node of new order not within deviation range"),
    (_no_node_position, "noRouteError", "order route is not traversable: missing nodePosition"),
]


async def test_a_malformed_order_is_answered_with_an_error_in_the_state(
        start_agvs, mqtt_probe, agv):
    a = agv("a1", 0, 0, actions=["openDoor"])
    agvs = start_agvs([a])
    async with mqtt_probe(topic(a, "state")) as probe:
        master = Master(probe)
        for i, (mutate, error_type, description) in enumerate(MALFORMED):
            order = {"headerId": 100 + i, "timestamp": timestamp(), "version": "2.0.0",
                     "manufacturer": "socm", "serialNumber": "a1", "orderId": f"bad-{i}",
                     "orderUpdateId": 0,
                     "nodes": [node("n1", 0, 0, 0), node("n2", 2, 1, 0)],
                     "edges": [edge("e1", 1, "n1", "n2")]}
            mutate(order)
            await probe.publish(topic(a, "order"), order)
            ref = {"referenceKey": "headerId", "referenceValue": str(100 + i)}
            state = (await probe.wait_for(topic(a, "state"), lambda s, ref=ref: any(
                ref in e["errorReferences"] for e in s["errors"]))).payload
            error = next(e for e in state["errors"] if ref in e["errorReferences"])
            assert error["errorType"] == error_type, mutate.__name__
            assert description in error["errorDescription"], (mutate.__name__, error)
            assert error["errorLevel"] == "WARNING"
            assert {"referenceKey": "topic", "referenceValue": "order"} in error["errorReferences"]
            assert state["orderId"] == ""  # rejected: no order taken
        # rejections add up in state.errors until an order is accepted
        assert len(state["errors"]) == len(MALFORMED)

        # a payload that is not JSON is dropped: no error in the state, a line on stderr
        await probe.publish(topic(a, "order"), b"{not json")
        assert "Drop inbound message" in agvs.wait_for_stderr("uagv/v2/socm/a1/order")

        # the next valid order is accepted, and clears the rejections
        await master.order(a, "good", [node("n1", 0, 0, 0), node("n2", 2, 1, 0)],
                           [edge("e1", 1, "n1", "n2")])
        state = (await probe.wait_for(topic(a, "state"), lambda s: s["orderId"] == "good")).payload
        assert state["errors"] == []


async def test_after_a_broker_restart_the_agvs_reconnect_and_say_online_again(
        mosquitto, start_agvs, mqtt_probe, three):
    start_agvs(three)
    async with mqtt_probe("uagv/v2/+/+/connection") as probe:
        for a in three:
            await probe.wait_for(topic(a, "connection"), lambda c: c["connectionState"] == "ONLINE")
    mosquitto.restart()  # persistence off: the retained ONLINEs are gone with it
    async with mqtt_probe("uagv/v2/+/+/connection", "uagv/v2/+/+/state") as probe:
        for a in three:
            online = await probe.wait_for(topic(a, "connection"),
                                          lambda c: c["connectionState"] == "ONLINE", timeout=20)
            assert online.payload["headerId"] > 0  # the same client, a later message
        # and they are subscribed again: each answers a stateRequest
        master = Master(probe)
        for a in three:
            await master.instant(a, action(f"sr-{a['serialNumber']}", "stateRequest"))
        for a in three:
            await probe.wait_for(topic(a, "state"),
                                 status(f"sr-{a['serialNumber']}", "FINISHED"))


async def test_a_broker_with_passwords_and_an_acl(mosquitto_factory, start_agvs, mqtt_probe,
                                                  agv):
    import aiomqtt

    acl = ("user agv\ntopic readwrite uagv/#\n"
           "user master\ntopic readwrite uagv/#\n"
           "user viewer\ntopic read uagv/#\n")
    broker = mosquitto_factory(users={"agv": "agv-pw", "master": "master-pw",
                                      "viewer": "viewer-pw"}, acl=acl)
    a = agv("a1", 0, 0)
    start_agvs([a], broker=broker, username="agv", password="agv-pw")

    with pytest.raises(aiomqtt.MqttError):
        async with mqtt_probe("#", broker=broker):
            pass
    with pytest.raises(aiomqtt.MqttError):
        async with mqtt_probe("#", broker=broker, username="master", password="wrong"):
            pass

    async with mqtt_probe(topic(a, "connection"), topic(a, "state"), broker=broker,
                          username="master", password="master-pw") as probe, \
            mqtt_probe(broker=broker, username="viewer", password="viewer-pw") as viewer:
        online = await probe.wait_for(topic(a, "connection"))
        assert online.payload["connectionState"] == "ONLINE"
        # the viewer may read but not write: its order never reaches the AGV (at QoS 1,
        # the broker has handled it when publish returns)
        await Master(viewer).order(a, "from-viewer", [node("n1", 0, 0, 0)], [], qos=1)
        await Master(probe).instant(a, action("sr-1", "stateRequest"))
        state = (await probe.wait_for(topic(a, "state"), status("sr-1", "FINISHED"))).payload
        assert state["orderId"] == "" and state["errors"] == []


@pytest.mark.parametrize(("entry", "message"), [
    ({"factsheet": {"physicalParameters": {"speedMax": "fast"}}}, "invalid factsheet"),
    ({"actions": ["pick"]}, "action types defined twice: pick"),
    ({"position": {"x": 0, "y": 0}}, "position must be"),
])
def test_a_bad_agvs_json_stops_the_process_with_its_reason(start_agvs, agv, entry, message):
    with pytest.raises(AssertionError, match=message):
        start_agvs([{**agv("a1"), **entry}])
