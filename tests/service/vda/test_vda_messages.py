"""VDA 5050's messages (socm.service.vda.messages) against the standard's own JSON schemas.

The schemas (``schemas/2.0.0``, ``schemas/2.1.0``, see their README) are the judge:
what socm writes for a version validates against that version's schema, what the
schema accepts from an AGV parses, and what it refuses (every required field left out,
every field of a wrong type, an enumeration's wrong value, a number out of range) is
refused by ``parse`` with ``invalid_message``. Where socm reads otherwise than a schema
(the text wins, or the schema is broken), a test says so.
"""

from __future__ import annotations

import copy
import json
import subprocess
import sys
import time
from datetime import UTC, datetime, timedelta, timezone
from functools import cache
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from jsonschema import Draft202012Validator

import socm
from socm.service.vda import messages as vda
from socm.service.vda.messages import (
    MAX_DEPTH,
    MAX_PAYLOAD,
    Edge,
    Node,
    NodePosition,
    VdaMessageError,
    action,
    dump,
    encode,
    instant_actions_message,
    order_message,
    parse,
)

SCHEMAS = Path(__file__).parent / "schemas"
VERSIONS = ("2.0.0", "2.1.0")
STAMP = "2026-12-18T11:40:03.12Z"


# -- the schemas -----------------------------------------------------------------------
def _file(kind: str, version: str) -> Path:
    name = "factsheet.json" if (kind, version) == ("factsheet", "2.0.0") else f"{kind}.schema"
    return SCHEMAS / version / name


@cache
def official(kind: str, version: str) -> dict[str, Any]:
    return json.loads(_file(kind, version).read_text(encoding="utf-8"))


_KEYWORDS = {"$schema", "title", "description", "subtopic", "type", "required",
             "properties", "items", "enum", "minimum", "maximum", "unit", "format",
             "examples"}


def _intended(schema: dict[str, Any]) -> dict[str, Any]:
    """2.0.0's factsheet.json as it was meant (and as socm reads it): its definitions put
    beside ``properties`` moved into it, at the top and in ``maxArrayLens``, and a load
    set's ``theta`` a number (as in the state, and 2.1.0)."""
    fixed = {k: v for k, v in schema.items() if k in _KEYWORDS}
    fixed["properties"] = {k: copy.deepcopy(v) for k, v in schema.items()
                           if k not in _KEYWORDS}
    lens = fixed["properties"]["protocolLimits"]["properties"]["maxArrayLens"]
    lens["properties"] = {k: lens.pop(k) for k in list(lens) if k not in _KEYWORDS}
    box = (fixed["properties"]["loadSpecification"]["properties"]["loadSets"]["items"]
           ["properties"]["boundingBoxReference"]["properties"]["theta"])
    box["type"] = "number"
    return fixed


@cache
def schema(kind: str, version: str) -> dict[str, Any]:
    """The schema socm is held to: the official one (2.0.0's factsheet: as intended)."""
    if (kind, version) == ("factsheet", "2.0.0"):
        return _intended(official(kind, version))
    return official(kind, version)


@cache
def _validator(kind: str, version: str, intended: bool = True) -> Draft202012Validator:
    chosen = schema(kind, version) if intended else official(kind, version)
    return Draft202012Validator(chosen, format_checker=Draft202012Validator.FORMAT_CHECKER)


def schema_errors(kind: str, version: str, message: Any, intended: bool = True) -> list[str]:
    return [f"{'/'.join(map(str, e.absolute_path))}: {e.message}"
            for e in _validator(kind, version, intended).iter_errors(message)]


def test_the_schemas_are_the_repository_s_and_draft_2020_12():
    names = {p.relative_to(SCHEMAS).as_posix() for p in SCHEMAS.rglob("*") if p.is_file()}
    kinds = ("connection", "instantActions", "order", "state", "visualization")
    assert names == ({"LICENSE.txt", "README.md", "2.0.0/factsheet.json",
                      "2.1.0/factsheet.schema"}
                     | {f"{v}/{k}.schema" for v in VERSIONS for k in kinds})
    licence = (SCHEMAS / "LICENSE.txt").read_text(encoding="utf-8")
    assert licence.startswith("Copyright 2024 Verband der Automobilindustrie")
    assert "Permission is hereby granted, free of charge" in licence  # MIT's words
    readme = (SCHEMAS / "README.md").read_text(encoding="utf-8")
    assert "a8974b1f8bc412f72cca237f14c5578fe1b01224" in readme
    assert "511d01d71587e8a3dc5e71d4f41dc52466f4284c" in readme
    for kind in (*kinds, "factsheet"):
        for version in VERSIONS:
            chosen = official(kind, version)
            assert chosen["$schema"] == "https://json-schema.org/draft/2020-12/schema"
            Draft202012Validator.check_schema(chosen)
            Draft202012Validator.check_schema(schema(kind, version))


# -- (a) what master control writes validates against its version's schema -------------
def _header(version: str, **more: Any) -> dict[str, Any]:
    return {"header_id": 7, "manufacturer": "acme", "serial_number": "agv-001",
            "version": version, "timestamp": STAMP, **more}


def one_node_order(version: str) -> vda.Order:
    pick = action("pick", blocking_type="HARD", action_id="pick-1",
                  parameters={"stationType": "floor", "loadType": "EPAL", "height": 0.1})
    return order_message(**_header(version), order_id="order-1", order_update_id=0,
                         nodes=[Node(nodeId="station-1", sequenceId=0, released=True,
                                     actions=[pick])])


def two_node_order(version: str) -> vda.Order:
    here = Node(nodeId="n0", sequenceId=0, released=True,
                nodePosition=NodePosition(x=0.0, y=0.0, theta=0.0, mapId="hall-a"))
    there = Node(nodeId="n2", sequenceId=2, released=True, nodeDescription="dock 4",
                 nodePosition=NodePosition(x=10.0, y=4.0, theta=1.5708,
                                           allowedDeviationXY=0.1, allowedDeviationTheta=0.05,
                                           mapId="hall-a", mapDescription="ground floor"),
                 actions=[action("drop", blocking_type="HARD", action_id="drop-1")])
    aisle = Edge(edgeId="e1", sequenceId=1, released=True, startNodeId="n0", endNodeId="n2",
                 edgeDescription="aisle 3", maxSpeed=1.5, maxHeight=2.0, minHeight=0.1,
                 orientation=0.0, direction="straight", rotationAllowed=True,
                 maxRotationSpeed=0.5, length=10.8,
                 trajectory=vda.Trajectory(degree=1, knotVector=[0.0, 0.0, 1.0, 1.0],
                                           controlPoints=[vda.ControlPoint(x=0.0, y=0.0),
                                                          vda.ControlPoint(x=10.0, y=4.0,
                                                                           weight=1.0)]),
                 actions=[action("beep", blocking_type="NONE", action_id="beep-1")])
    return order_message(**_header(version), order_id="order-2", order_update_id=0,
                         nodes=[here, there], edges=[aisle])


def team_member_order(version: str) -> vda.Order:
    """Robot #2 of task-7's team of three: to the task's place (the base), wait there for
    its team, do its part, then (the horizon, not yet released) on to park."""
    wait = action("waitForTrigger", blocking_type="HARD", action_id="task-7-wait",
                  parameters={"triggerType": "teamAssembled"},
                  description="wait for Robot #1 and Robot #3")
    part = action("socmTask", blocking_type="SOFT", action_id="task-7-part",
                  parameters={"taskId": "task-7", "team": ["Robot #1", "Robot #2", "Robot #3"],
                              "coverage": 0.71, "lead": False})
    nodes = [Node(nodeId="dock-2", sequenceId=0, released=True,
                  nodePosition=NodePosition(x=1.0, y=1.0, mapId="hall-a")),
             Node(nodeId="door-west", sequenceId=2, released=True,
                  nodePosition=NodePosition(x=25.0, y=3.5, theta=-1.5708,
                                            allowedDeviationXY=0.25, mapId="hall-a"),
                  actions=[wait, part]),
             Node(nodeId="park-1", sequenceId=4, released=False,
                  nodePosition=NodePosition(x=30.0, y=0.0, mapId="hall-a"))]
    edges = [Edge(edgeId="dock-2>door-west", sequenceId=1, released=True,
                  startNodeId="dock-2", endNodeId="door-west", maxSpeed=1.0),
             Edge(edgeId="door-west>park-1", sequenceId=3, released=False,
                  startNodeId="door-west", endNodeId="park-1")]
    return order_message(**_header(version), order_id="task-7/Robot #2", order_update_id=3,
                         zone_set_id="hall-a-zones", nodes=nodes, edges=edges)


def instant_actions(version: str, *names: str) -> vda.InstantActions:
    blocking = {"cancelOrder": "HARD", "factsheetRequest": "NONE"}
    return instant_actions_message(**_header(version), actions=[
        action(name, blocking_type=blocking[name], action_id=f"{name}-1") for name in names])


ORDERS = {"one node with an action": one_node_order, "two nodes and an edge": two_node_order,
          "a team member's order": team_member_order}
INSTANT = {"cancelOrder": ("cancelOrder",), "factsheetRequest": ("factsheetRequest",),
           "both": ("cancelOrder", "factsheetRequest")}


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("example", ORDERS)
def test_an_order_validates_against_its_version_s_schema(example, version):
    written = dump(ORDERS[example](version))
    assert schema_errors("order", version, written) == []
    assert written["version"] == version and written["timestamp"] == "2026-12-18T11:40:03.120Z"
    # ... and reads back as the same message
    again = parse("order", encode(ORDERS[example](version)), version=version)
    assert dump(again) == written


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("example", INSTANT)
def test_instant_actions_validate_against_their_version_s_schema(example, version):
    written = dump(instant_actions(version, *INSTANT[example]))
    assert schema_errors("instantActions", version, written) == []
    again = parse("instantActions", encode(instant_actions(version, *INSTANT[example])),
                  version=version)
    assert dump(again) == written


def test_a_2_0_0_instant_action_names_its_type_both_ways():
    """2.0.0's schema requires ``actionName``, its text says ``actionType``: both, equal."""
    message = instant_actions("2.1.0", "cancelOrder")
    newer, older = dump(message), dump(message, "2.0.0")
    assert newer["actions"] == [{"actionType": "cancelOrder", "actionId": "cancelOrder-1",
                                 "blockingType": "HARD"}]
    assert older["actions"] == [{**newer["actions"][0], "actionName": "cancelOrder"}]
    assert (newer["version"], older["version"]) == ("2.1.0", "2.0.0")
    # without actionName, 2.0.0's schema refuses it
    assert schema_errors("instantActions", "2.0.0", newer) != []
    # a 2.0.0 AGV's message with either name reads
    for name in ("actionType", "actionName"):
        sent = {**older, "actions": [{name: "cancelOrder", "actionId": "c",
                                      "blockingType": "HARD"}]}
        read = parse("instantActions", json.dumps(sent).encode(), version="2.0.0")
        assert read.actions[0].actionType == "cancelOrder"


def test_a_2_0_0_node_position_names_its_deviation_both_ways():
    message = two_node_order("2.1.0")
    newer = dump(message)["nodes"][1]["nodePosition"]
    older = dump(message, "2.0.0")["nodes"][1]["nodePosition"]
    assert "allowedDeviationXy" not in newer
    assert older["allowedDeviationXy"] == older["allowedDeviationXY"] == 0.1
    sent = dump(message, "2.0.0")
    del sent["nodes"][1]["nodePosition"]["allowedDeviationXY"]  # the schema's name alone
    assert schema_errors("order", "2.0.0", sent) == []
    read = parse("order", json.dumps(sent).encode(), version="2.0.0")
    assert read.nodes[1].nodePosition is not None
    assert read.nodes[1].nodePosition.allowedDeviationXY == 0.1
    sent["nodes"][1]["nodePosition"]["allowedDeviationXY"] = 0.2  # both, differing
    with pytest.raises(VdaMessageError) as info:
        parse("order", json.dumps(sent).encode(), version="2.0.0")
    assert info.value.code == "invalid_message"


def _with_2_1_fields(orientation: str = "TANGENTIAL", value: Any = "x") -> vda.Order:
    order = two_node_order("2.1.0")
    edge = order.edges[0]
    edge.orientationType = orientation  # type: ignore[assignment]
    edge.corridor = vda.Corridor(leftWidth=0.5, rightWidth=0.25,
                                 corridorRefPoint="KINEMATICCENTER")
    order.nodes[1].actions[0].actionParameters = [vda.ActionParameter(key="k", value=value)]
    return order


def test_2_1_0_s_edge_fields_are_left_out_of_a_2_0_0_order():
    order = _with_2_1_fields()
    newer, older = dump(order), dump(order, "2.0.0")
    assert newer["edges"][0]["corridor"] == {"leftWidth": 0.5, "rightWidth": 0.25,
                                             "corridorRefPoint": "KINEMATICCENTER"}
    assert newer["edges"][0]["orientationType"] == "TANGENTIAL"
    assert "corridor" not in older["edges"][0] and "orientationType" not in older["edges"][0]
    assert schema_errors("order", "2.1.0", newer) == []
    assert schema_errors("order", "2.0.0", older) == []
    # a 2.0.0 order that has them is not one (master control's messages are exact)
    with pytest.raises(VdaMessageError) as info:
        parse("order", json.dumps({**older, "edges": newer["edges"]}).encode(),
              version="2.0.0")
    assert info.value.code == "invalid_message"
    assert "corridor, orientationType: not in version 2.0" in info.value.message


@pytest.mark.parametrize(("orientation", "value", "says"), [
    ("GLOBAL", "x", "edge 'e1': a GLOBAL orientation is 2.1.0's"),
    ("TANGENTIAL", {"lhd": "LHD1", "depth": 1.2}, "action parameter 'k': an object"),
])
def test_what_2_0_0_cannot_say_is_refused_not_dropped(orientation, value, says):
    order = _with_2_1_fields(orientation, value)
    assert schema_errors("order", "2.1.0", dump(order)) == []
    with pytest.raises(VdaMessageError) as info:
        dump(order, "2.0.0")
    assert info.value.code == "not_in_version"
    assert says in info.value.message
    # ... and a 2.0.0 order that says it is not one
    sent = dump(order)
    sent["version"] = "2.0.0"
    del sent["edges"][0]["corridor"]
    if orientation == "TANGENTIAL":
        del sent["edges"][0]["orientationType"]
    with pytest.raises(VdaMessageError) as info:
        parse("order", _bytes(sent), version="2.0.0")
    assert info.value.code == "invalid_message"


def test_outbound_messages_are_exactly_the_schema_s_fields():
    with pytest.raises(ValueError, match="extra"):
        Node(nodeId="n", sequenceId=0, released=True, nodeDescripton="typo")  # type: ignore[call-arg]
    with pytest.raises(ValueError):
        Node(nodeId="n", sequenceId=-1, released=True)
    with pytest.raises(ValueError):
        action("pick", blocking_type="hard")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        NodePosition(x=float("nan"), y=0.0, mapId="m")
    with pytest.raises(ValueError):  # naive: which zone?
        order_message(**{**_header("2.1.0"), "timestamp": datetime(2026, 12, 18)},
                      order_id="o", order_update_id=0, nodes=[])
    with pytest.raises(ValueError, match="1.1.0"):
        order_message(**_header("1.1.0"), order_id="o", order_update_id=0, nodes=[])
    with pytest.raises(ValueError, match="1.3.2"):
        dump(one_node_order("2.1.0"), "1.3.2")
    node = Node(nodeId="n", sequenceId=0, released=True)
    with pytest.raises(ValueError):
        node.released = "yes"  # type: ignore[assignment]
    assert dump(one_node_order("2.1.0"))["nodes"][0]["actions"][0]["actionParameters"] == [
        {"key": "stationType", "value": "floor"}, {"key": "loadType", "value": "EPAL"},
        {"key": "height", "value": 0.1}]


def test_an_action_gets_a_new_id_unless_given_one():
    first, second = action("stateRequest", blocking_type="NONE"), \
        action("stateRequest", blocking_type="NONE")
    assert first.actionId != second.actionId and len(first.actionId) == 36


def test_encode_is_compact_utf_8_json():
    order = one_node_order("2.1.0")
    order.nodes[0].nodeDescription = "Tür 3"
    payload = encode(order)
    assert b" " not in payload.replace(b"T\xc3\xbcr 3", b"")
    assert json.loads(payload.decode("utf-8")) == dump(order)


# -- timestamps ----------------------------------------------------------------------------
@pytest.mark.parametrize(("text", "moment"), [
    ("2017-04-15T11:40:03.12Z", datetime(2017, 4, 15, 11, 40, 3, 120000, UTC)),
    ("2017-04-15T11:40:03Z", datetime(2017, 4, 15, 11, 40, 3, tzinfo=UTC)),
    ("2017-04-15T11:40:03.123Z", datetime(2017, 4, 15, 11, 40, 3, 123000, UTC)),
    ("2017-04-15T11:40:03.123456789Z", datetime(2017, 4, 15, 11, 40, 3, 123456, UTC)),
    ("2017-04-15t11:40:03.1z", datetime(2017, 4, 15, 11, 40, 3, 100000, UTC)),
    ("2017-04-15T13:40:03.12+02:00", datetime(2017, 4, 15, 11, 40, 3, 120000, UTC)),
    ("2017-04-15T00:10:00-01:30", datetime(2017, 4, 15, 1, 40, tzinfo=UTC)),
    ("2017-04-15T11:40:03-00:00", datetime(2017, 4, 15, 11, 40, 3, tzinfo=UTC)),
])
def test_the_standard_s_timestamps_read_in_utc(text, moment):
    assert vda.parse_timestamp(text) == moment
    assert vda.parse_timestamp(text).tzinfo is UTC
    assert Draft202012Validator.FORMAT_CHECKER.conforms(text, "date-time")


@pytest.mark.parametrize("text", [
    "2017-04-15T11:40:03.12",  # no zone
    "2017-04-15 11:40:03Z", "2017-04-15", "11:40:03Z", "2017-04-15T11:40Z",
    "2017-04-15T11:40:03,12Z", "2017-04-15T11:40:03.Z", "2017-04-15T11:40:03+0200",
    "2017-02-30T11:40:03Z", "2017-04-15T24:00:00Z", "2017-04-15T23:59:60Z",
    "2017-04-15T11:40:03+24:00", "0000-01-01T00:00:00Z", "２017-04-15T11:40:03Z",
    "2017-04-15T11:40:03.12Z ", "",
])
def test_other_timestamps_are_refused_as_the_schema_s_format_does(text):
    with pytest.raises(ValueError):
        vda.parse_timestamp(text)
    if text != "0000-01-01T00:00:00Z":  # RFC 3339 has a year 0; Python does not
        assert not Draft202012Validator.FORMAT_CHECKER.conforms(text, "date-time")


def test_timestamps_are_written_in_utc_to_the_millisecond():
    zone = timezone(timedelta(hours=2))
    assert vda.format_timestamp(datetime(2026, 12, 18, 13, 40, 3, 120999, zone)) == \
        "2026-12-18T11:40:03.120Z"
    assert vda.format_timestamp(datetime(999, 1, 2, 3, 4, 5, tzinfo=UTC)) == \
        "0999-01-02T03:04:05.000Z"
    with pytest.raises(ValueError, match="naive"):
        vda.format_timestamp(datetime(2026, 12, 18))
    now = vda.timestamp_now()
    assert len(now) == 24 and now.endswith("Z") and now[19] == "."
    assert abs(vda.parse_timestamp(now) - datetime.now(UTC)) < timedelta(seconds=5)


@given(st.datetimes(timezones=st.just(UTC)))
def test_a_written_timestamp_reads_back_to_the_millisecond(moment):
    text = vda.format_timestamp(moment)
    assert Draft202012Validator.FORMAT_CHECKER.conforms(text, "date-time")
    assert vda.parse_timestamp(text) == moment.replace(
        microsecond=moment.microsecond // 1000 * 1000)


# -- (b) what an AGV sends ---------------------------------------------------------------
def _head(version: str) -> dict[str, Any]:
    return {"headerId": 42, "timestamp": STAMP, "version": version, "manufacturer": "acme",
            "serialNumber": "agv-001"}


def full_state(version: str) -> dict[str, Any]:
    """Every field of a state (2.1.0's too: a 2.0.0 AGV's are fields 2.0.0 ignores)."""
    return {
        **_head(version),
        "maps": [{"mapId": "hall-a", "mapVersion": "3", "mapDescription": "ground floor",
                  "mapStatus": "ENABLED"}],
        "orderId": "task-7/Robot #2", "orderUpdateId": 3, "zoneSetId": "hall-a-zones",
        "lastNodeId": "dock-2", "lastNodeSequenceId": 0, "driving": True, "paused": False,
        "newBaseRequest": False, "distanceSinceLastNode": 1.5, "operatingMode": "AUTOMATIC",
        "nodeStates": [{"nodeId": "door-west", "sequenceId": 2, "nodeDescription": "door",
                        "released": True,
                        "nodePosition": {"x": 25.0, "y": 3.5, "theta": -1.57,
                                         "mapId": "hall-a"}}],
        "edgeStates": [{"edgeId": "dock-2>door-west", "sequenceId": 1,
                        "edgeDescription": "aisle", "released": True,
                        "trajectory": {"degree": 1, "knotVector": [0, 0, 1, 1],
                                       "controlPoints": [{"x": 1.0, "y": 1.0, "weight": 1.0},
                                                         {"x": 25.0, "y": 3.5,
                                                          "weight": 1.0}]}}],
        "agvPosition": {"x": 2.5, "y": 1.0, "theta": 0.38, "mapId": "hall-a",
                        "mapDescription": "ground floor", "positionInitialized": True,
                        "localizationScore": 0.9, "deviationRange": 0.05},
        "velocity": {"vx": 1.0, "vy": 0.0, "omega": 0.1},
        "loads": [{"loadId": "pallet-9", "loadType": "EPAL", "loadPosition": "front",
                   "boundingBoxReference": {"x": 0.0, "y": 0.0, "z": 0.1, "theta": 0.0},
                   "loadDimensions": {"length": 1.2, "width": 0.8, "height": 1.0},
                   "weight": 250.0}],
        "actionStates": [{"actionId": "task-7-wait", "actionType": "waitForTrigger",
                          "actionDescription": "wait for the team",
                          "actionStatus": "WAITING", "resultDescription": ""}],
        "batteryState": {"batteryCharge": 80.5, "batteryVoltage": 48.2, "batteryHealth": 95,
                         "charging": False, "reach": 12000},
        "errors": [{"errorType": "noRoute",
                    "errorReferences": [{"referenceKey": "nodeId", "referenceValue": "n4"}],
                    "errorDescription": "no route to n4", "errorHint": "check the map",
                    "errorLevel": "WARNING"}],
        "information": [{"infoType": "battery",
                         "infoReferences": [{"referenceKey": "headerId",
                                             "referenceValue": "41"}],
                         "infoDescription": "charge soon", "infoLevel": "INFO"}],
        "safetyState": {"eStop": "NONE", "fieldViolation": False},
    }


def minimal_state(version: str) -> dict[str, Any]:
    return {**_head(version), "orderId": "", "orderUpdateId": 0, "lastNodeId": "",
            "lastNodeSequenceId": 0, "driving": False, "operatingMode": "MANUAL",
            "nodeStates": [], "edgeStates": [], "actionStates": [],
            "batteryState": {"batteryCharge": 20, "charging": True}, "errors": [],
            "safetyState": {"eStop": "AUTOACK", "fieldViolation": True}}


def connection(version: str, state: str) -> dict[str, Any]:
    return {**_head(version), "connectionState": state}


def visualization(version: str) -> dict[str, Any]:
    return {**_head(version),
            "agvPosition": {"x": 2.5, "y": 1.0, "theta": 0.38, "mapId": "hall-a",
                            "positionInitialized": True, "localizationScore": 0.9,
                            "deviationRange": 0.05},
            "velocity": {"vx": 1.0, "vy": 0.0, "omega": 0.1}}


def factsheet(version: str) -> dict[str, Any]:
    lens = ["order.nodes", "order.edges", "node.actions", "edge.actions",
            "actions.actionsParameters", "instantActions", "trajectory.knotVector",
            "trajectory.controlPoints", "state.nodeStates", "state.edgeStates", "state.loads",
            "state.actionStates", "state.errors", "state.information",
            "error.errorReferences", "information.infoReferences"]
    return {
        **_head(version), "headerId": 0,
        "typeSpecification": {"seriesName": "Carrier One", "seriesDescription": "a carrier",
                              "agvKinematic": "DIFF", "agvClass": "CARRIER",
                              "maxLoadMass": 500, "localizationTypes": ["NATURAL", "REFLECTOR"],
                              "navigationTypes": ["AUTONOMOUS", "VIRTUAL_LINE_GUIDED"]},
        "physicalParameters": {"speedMin": 0.01, "speedMax": 2.0, "accelerationMax": 1.0,
                               "decelerationMax": 1.5, "heightMin": 0.3, "heightMax": 0.5,
                               "width": 0.8, "length": 1.2},
        "protocolLimits": {
            "maxStringLens": {"msgLen": 100000, "topicSerialLen": 32, "topicElemLen": 32,
                              "idLen": 64, "idNumericalOnly": False, "enumLen": 32,
                              "loadIdLen": 32},
            "maxArrayLens": {name: 16 + i for i, name in enumerate(lens)},
            "timing": {"minOrderInterval": 0.5, "minStateInterval": 0.2,
                       "defaultStateInterval": 30.0, "visualizationInterval": 0.1}},
        "protocolFeatures": {
            "optionalParameters": [{"parameter": "order.nodes.nodePosition.allowedDeviationXY",
                                    "support": "SUPPORTED", "description": "within 5 cm"}],
            "agvActions": [
                {"actionType": "pick", "actionDescription": "pick a load",
                 "actionScopes": ["NODE", "EDGE"],
                 "actionParameters": [{"key": "stationType", "valueDataType": "STRING",
                                       "description": "where", "isOptional": False}],
                 "resultDescription": "the load's id"},
                {"actionType": "cancelOrder", "actionScopes": ["INSTANT"]}]},
        "agvGeometry": {
            "wheelDefinitions": [{"type": "DRIVE", "isActiveDriven": True,
                                  "isActiveSteered": False,
                                  "position": {"x": 0.0, "y": 0.3, "theta": 0.0},
                                  "diameter": 0.2, "width": 0.05, "centerDisplacement": 0.0,
                                  "constraints": "none"}],
            "envelopes2d": [{"set": "mechanical", "description": "unloaded",
                             "polygonPoints": [{"x": 0.6, "y": 0.4}, {"x": -0.6, "y": 0.4},
                                               {"x": -0.6, "y": -0.4}]}],
            "envelopes3d": [{"set": "mechanical", "format": "DXF", "data": {"layers": 1},
                             "url": "https://example.com/carrier-one.dxf"}]},
        "loadSpecification": {
            "loadPositions": ["front"],
            "loadSets": [{"setName": "DEFAULT", "loadType": "EPAL", "loadPositions": ["front"],
                          "boundingBoxReference": {"x": 0, "y": 0, "z": 0.1, "theta": 0},
                          "loadDimensions": {"length": 1.2, "width": 0.8, "height": 1.0},
                          "maxWeight": 500, "minLoadhandlingHeight": 0.0,
                          "maxLoadhandlingHeight": 0.1, "minLoadhandlingDepth": 0.0,
                          "maxLoadhandlingDepth": 1.2, "minLoadhandlingTilt": 0.0,
                          "maxLoadhandlingTilt": 0.0, "agvSpeedLimit": 1.0,
                          "agvAccelerationLimit": 0.5, "agvDecelerationLimit": 0.5,
                          "pickTime": 10, "dropTime": 8}]},
        "vehicleConfig": {"versions": [{"key": "softwareVersion", "value": "v1.12.4"}],
                          "network": {"dnsServers": ["10.0.0.1"], "ntpServers": ["10.0.0.1"],
                                      "localIpAddress": "10.0.0.20",
                                      "netmask": "255.255.255.0",
                                      "defaultGateway": "10.0.0.1"}},
    }


INBOUND = {
    "full state": ("state", full_state),
    "minimal state": ("state", minimal_state),
    "connection ONLINE": ("connection", lambda v: connection(v, "ONLINE")),
    "connection CONNECTIONBROKEN": ("connection", lambda v: connection(v, "CONNECTIONBROKEN")),
    "connection OFFLINE": ("connection", lambda v: connection(v, "OFFLINE")),
    "visualization": ("visualization", visualization),
    "factsheet": ("factsheet", factsheet),
}


def _bytes(message: Any) -> bytes:
    return json.dumps(message).encode("utf-8")


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("example", INBOUND)
def test_an_agv_s_message_that_its_schema_accepts_parses(example, version):
    kind, build = INBOUND[example]
    message = build(version)
    assert schema_errors(kind, version, message) == []
    assert schema_errors(kind, version, message, intended=False) == []
    parsed = parse(kind, _bytes(message), version=version)
    assert kind == type(parsed).TOPIC
    assert parsed.timestamp == datetime(2026, 12, 18, 11, 40, 3, 120000, UTC)
    assert (parsed.manufacturer, parsed.serialNumber, parsed.version) == \
        ("acme", "agv-001", version)


def test_what_a_state_says_is_read():
    state = parse("state", _bytes(full_state("2.1.0")), version="2.1.0")
    assert state.batteryState.batteryCharge == 80.5 and state.driving is True
    assert state.agvPosition is not None and state.agvPosition.mapId == "hall-a"
    assert state.maps is not None and state.maps[0].mapStatus == "ENABLED"
    assert state.errors[0].errorHint == "check the map"
    assert state.actionStates[0].actionStatus == "WAITING"
    older = parse("state", _bytes(full_state("2.0.0")), version="2.0.0")
    assert older.maps is None and older.errors[0].errorHint is None  # 2.1.0's: not 2.0.0's
    sheet = parse("factsheet", _bytes(factsheet("2.1.0")), version="2.1.0")
    assert sheet.protocolLimits.maxArrayLens.orderNodes == 16
    assert sheet.vehicleConfig is not None
    assert parse("factsheet", _bytes(factsheet("2.0.0")), version="2.0.0").vehicleConfig is None


def test_an_agv_s_own_fields_are_ignored():
    message = full_state("2.1.0")
    message["vendorExtension"] = {"anything": [1, "two", None]}
    message["batteryState"]["cellTemperatures"] = [31.5, 32.0]
    assert schema_errors("state", "2.1.0", message) == []
    state = parse("state", _bytes(message), version="2.1.0")
    assert not hasattr(state, "vendorExtension")
    assert state == parse("state", _bytes(full_state("2.1.0")), version="2.1.0")


def test_a_parsed_message_is_frozen():
    state = parse("state", _bytes(minimal_state("2.1.0")), version="2.1.0")
    with pytest.raises(ValueError):
        state.driving = True  # type: ignore[misc]


# The table: every required field left out, every declared field of a wrong type (and
# null), every enumeration's wrong value, every number out of its range, a timestamp that
# is none -- generated from the schema and the example, each checked twice: the schema
# refuses it, and parse says invalid_message.
_WRONG = {"string": [7, None], "number": ["7", True, None], "integer": [7.5, "7", True, None],
          "boolean": ["true", 1, None], "array": [{"0": 1}, "x", None],
          "object": [["x"], "x", None]}
_GONE = object()


def _json_type(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int) or (isinstance(value, float) and value.is_integer()):
        return "integer"
    return {float: "number", str: "string", list: "array", dict: "object"}[type(value)]


def _resolve(root: dict[str, Any], node: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in node:
        target: Any = root
        for part in node["$ref"].removeprefix("#/").split("/"):
            target = target[part]
        node = target
    return node


def mutations(root: dict[str, Any], node: dict[str, Any], value: Any,
              path: tuple[str | int, ...] = ()) -> list[tuple[tuple[str | int, ...], str, Any]]:
    """``(path, what, new value or _GONE)``: each a violation of ``node`` at ``path``."""
    node = _resolve(root, node)
    found: list[tuple[tuple[str | int, ...], str, Any]] = []
    types = node.get("type", [])
    types = [types] if isinstance(types, str) else types
    if path and types:
        for t in types:
            for wrong in _WRONG.get(t, []):
                kind = _json_type(wrong)
                if kind not in types and not (kind == "integer" and "number" in types):
                    found.append((path, f"{t} as {kind}", wrong))
    if path and "enum" in node and types == ["string"]:
        found.append((path, "not in the enumeration", "NOT_A_VALUE"))
    if node.get("format") == "date-time":
        found.append((path, "not a date-time", "18.12.2026 11:40"))
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if "minimum" in node:
            found.append((path, "below its minimum", node["minimum"] - 1))
        if "maximum" in node:
            found.append((path, "above its maximum", node["maximum"] + 1))
    if isinstance(value, dict):
        properties = node.get("properties", {})
        found += [((*path, key), "required, left out", _GONE)
                  for key in node.get("required", []) if key in value]
        for key, child in value.items():
            if key in properties:
                found += mutations(root, properties[key], child, (*path, key))
    if isinstance(value, list) and "items" in node:
        for i, child in enumerate(value):
            found += mutations(root, node["items"], child, (*path, i))
    return found


def _mutated(message: Any, path: tuple[str | int, ...], new: Any) -> Any:
    result = copy.deepcopy(message)
    target = result
    for part in path[:-1]:
        target = target[part]
    if new is _GONE:
        del target[path[-1]]
    else:
        target[path[-1]] = new
    return result


def _where(path: tuple[str | int, ...]) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("example", ["full state", "minimal state", "connection ONLINE",
                                     "visualization", "factsheet"])
def test_every_violation_of_the_schema_is_refused(example, version):
    kind, build = INBOUND[example]
    message = build(version)
    table = mutations(schema(kind, version), schema(kind, version), message)
    wrong = []
    for path, what, new in table:
        if kind == "state" and version == "2.0.0" and new is _GONE and path[-1] in TOLERATED:
            continue  # (read as 2.1.0 reads them: below)
        sent = _mutated(message, path, new)
        if not schema_errors(kind, version, sent):
            wrong.append(f"{_where(path)} ({what}): the schema accepts it")
        try:
            parse(kind, _bytes(sent), version=version)
        except VdaMessageError as error:
            if error.code != "invalid_message":
                wrong.append(f"{_where(path)} ({what}): {error}")
        else:
            wrong.append(f"{_where(path)} ({what}): parsed")
    assert wrong == []
    # the table is the schema's whole: all of a full message's fields
    assert len(table) > {"full state": 300, "factsheet": 300}.get(example, 10)


#: What 2.0.0's state schema requires and is read as 2.1.0 reads it (optional): a vehicle
#: echoes its order's node positions and control points, where they are optional.
TOLERATED = {"theta", "weight"}


@pytest.mark.parametrize("path", [("nodeStates", 0, "nodePosition", "theta"),
                                  ("edgeStates", 0, "trajectory", "controlPoints", 0,
                                   "weight")])
def test_a_2_0_0_state_may_leave_out_what_its_order_did(path):
    sent = _mutated(INBOUND["full state"][1]("2.0.0"), path, _GONE)
    assert schema_errors("state", "2.0.0", sent) != []  # the schema would refuse it
    parse("state", _bytes(sent), version="2.0.0")  # read, as vda-5050-lib's states are


# a few of the table's rows by hand, and the version's differences
@pytest.mark.parametrize(("kind", "version", "path", "new"), [
    ("state", "2.0.0", ("batteryState", "batteryHealth"), 95.5),
    ("state", "2.0.0", ("batteryState", "reach"), 1.5),
    ("state", "2.1.0", ("batteryState", "batteryHealth"), 101),
    ("state", "2.1.0", ("batteryState", "reach"), -1),
    ("state", "2.1.0", ("loads", 0, "weight"), -1.0),
    ("state", "2.1.0", ("maps", 0, "mapStatus"), "ON"),
    ("state", "2.1.0", ("errors", 0, "errorHint"), 7),
    ("state", "2.1.0", ("batteryState", "charging"), _GONE),
    ("state", "2.1.0", ("operatingMode",), "automatic"),
    ("state", "2.1.0", ("driving",), "true"),
    ("state", "2.1.0", ("driving",), 1),
    ("state", "2.1.0", ("orderUpdateId",), "3"),
    ("state", "2.1.0", ("agvPosition", "localizationScore"), 1.5),
    ("state", "2.1.0", ("actionStates", 0, "actionStatus"), "DONE"),
    ("state", "2.1.0", ("timestamp",), "2026-12-18T11:40:03.12"),
    ("state", "2.1.0", ("timestamp",), 1797594003),
    ("connection", "2.0.0", ("connectionState",), "DISCONNECTED"),  # 2.0.0's description
    ("factsheet", "2.1.0", ("typeSpecification", "agvKinematic"), "TANK"),
    ("factsheet", "2.1.0", ("headerId",), -1),
    ("factsheet", "2.0.0", ("protocolLimits", "timing", "minStateInterval"), _GONE),
])
def test_a_violation_is_refused(kind, version, path, new):
    message = _mutated(next(build(version) for k, build in INBOUND.values() if k == kind),
                       path, new)
    assert schema_errors(kind, version, message) != []
    with pytest.raises(VdaMessageError) as info:
        parse(kind, _bytes(message), version=version)
    assert info.value.code == "invalid_message"
    assert _where(path) in info.value.message
    assert info.value.details and all(": " in line for line in info.value.details)


# ... and what one version requires or refuses, the other may not
@pytest.mark.parametrize(("version", "path", "new"), [
    ("2.1.0", ("nodeStates", 0, "nodePosition", "theta"), _GONE),
    ("2.1.0", ("edgeStates", 0, "trajectory", "controlPoints", 0, "weight"), _GONE),
    ("2.1.0", ("batteryState", "batteryHealth"), 95.5),
    ("2.0.0", ("batteryState", "batteryHealth"), 101),
    ("2.0.0", ("batteryState", "reach"), -1),
    ("2.0.0", ("loads", 0, "weight"), -1.0),
    ("2.0.0", ("maps",), "2.0.0 has no maps"),  # a field 2.0.0 does not know: ignored
    ("2.0.0", ("errors", 0, "errorHint"), 7),
    ("2.1.0", ("orderUpdateId",), 3.0),  # JSON's integers include 3.0
    ("2.1.0", ("headerId",), 2**32 - 1),
])
def test_what_the_version_s_schema_accepts_parses(version, path, new):
    message = _mutated(full_state(version), path, new)
    assert schema_errors("state", version, message) == []
    parse("state", _bytes(message), version=version)


def test_a_header_id_is_a_uint32_as_the_text_says():
    """(The schemas say integer; the text, uint32.)"""
    for wrong in (-1, 2**32):
        message = {**minimal_state("2.1.0"), "headerId": wrong}
        assert schema_errors("state", "2.1.0", message) == []
        with pytest.raises(VdaMessageError, match="headerId"):
            parse("state", _bytes(message), version="2.1.0")


def test_paused_is_an_action_status_as_the_texts_say():
    """Both texts list PAUSED, neither schema does; 2.1.0's text wins."""
    message = full_state("2.1.0")
    message["actionStates"][0]["actionStatus"] = "PAUSED"
    assert schema_errors("state", "2.1.0", message) != []
    for version in VERSIONS:
        message["version"] = version
        state = parse("state", _bytes(message), version=version)
        assert state.actionStates[0].actionStatus == "PAUSED"


def test_2_0_0_s_factsheet_schema_checks_only_its_required_names():
    """Its definitions sit beside ``properties``: socm applies them."""
    hollow = {"version": "2.0.0", "manufacturer": "acme", "serialNumber": "agv-001",
              **{name: {} for name in ("typeSpecification", "physicalParameters",
                                       "protocolLimits", "protocolFeatures", "agvGeometry",
                                       "loadSpecification")}}
    assert schema_errors("factsheet", "2.0.0", hollow, intended=False) == []
    assert schema_errors("factsheet", "2.0.0", hollow) != []
    with pytest.raises(VdaMessageError) as info:
        parse("factsheet", _bytes(hollow), version="2.0.0")
    assert info.value.code == "invalid_message"


def test_2_0_0_s_factsheet_typos_read_as_the_text_s_names():
    sheet = factsheet("2.0.0")
    sheet["typeSpecification"]["navigationTypes"] = ["PHYSICAL_LINDE_GUIDED"]
    load = sheet["loadSpecification"]["loadSets"][0]
    load["maxWeigth"] = load.pop("maxWeight")
    assert schema_errors("factsheet", "2.0.0", sheet) == []
    read = parse("factsheet", _bytes(sheet), version="2.0.0")
    assert read.typeSpecification.navigationTypes == ["PHYSICAL_LINE_GUIDED"]
    assert read.loadSpecification.loadSets is not None
    assert read.loadSpecification.loadSets[0].maxWeight == 500
    with pytest.raises(VdaMessageError):  # 2.1.0 has the names right
        sheet["version"] = "2.1.0"
        parse("factsheet", _bytes(sheet), version="2.1.0")


def test_blocking_types_read_as_the_text_s_array():
    """2.1.0's schema types ``blockingTypes`` so that no value validates."""
    sheet = factsheet("2.1.0")
    sheet["protocolFeatures"]["agvActions"][0]["blockingTypes"] = ["SOFT", "HARD"]
    assert schema_errors("factsheet", "2.1.0", sheet) != []
    read = parse("factsheet", _bytes(sheet), version="2.1.0")
    assert read.protocolFeatures.agvActions[0].blockingTypes == ["SOFT", "HARD"]
    sheet["protocolFeatures"]["agvActions"][0]["blockingTypes"] = ["FIRM"]
    with pytest.raises(VdaMessageError):
        parse("factsheet", _bytes(sheet), version="2.1.0")


# -- (c) payloads that are no message ---------------------------------------------------
def _code(payload: bytes, kind: str = "state", version: str = "2.1.0") -> str:
    with pytest.raises(VdaMessageError) as info:
        parse(kind, payload, version=version)
    assert info.value.code in vda.CODES
    return info.value.code


def _padded(size: int) -> bytes:
    """A valid minimal state of exactly ``size`` bytes (an AGV's own field pads it)."""
    base = _bytes({**minimal_state("2.1.0"), "pad": ""})
    return base.replace(b'"pad": ""', b'"pad": "' + b"x" * (size - len(base)) + b'"')


def test_a_payload_is_at_most_max_payload_bytes():
    assert len(_padded(MAX_PAYLOAD)) == MAX_PAYLOAD
    parse("state", _padded(MAX_PAYLOAD), version="2.1.0")
    assert _code(_padded(MAX_PAYLOAD + 1)) == "too_large"
    assert _code(b"[" * (MAX_PAYLOAD + 1)) == "too_large"  # before it is read at all
    assert _code(b"") == "empty"  # a retained message cleared


@pytest.mark.parametrize("payload", [
    b"{", b"{'headerId': 1}", b'{"a": 1} {"b": 2}', b'{"a": 1,}', b"\xff\xfe{}",
    b"\xef\xbb\xbf{}", '{"a": "é"}'.encode("latin-1"), '{}'.encode("utf-16"),
    b'{"a": NaN}', b'{"a": Infinity}', b'{"a": -Infinity}', b'{"a": 1, "a": 2}',
    b'{"a": "\\ud800"}', b'{"\\udfff": 1}', b'{"a": ["\\ud800x"]}', b"\x00",
])
def test_what_is_not_json_is_malformed_json(payload):
    assert _code(payload) == "malformed_json"


def test_a_surrogate_pair_is_a_character():
    message = {**minimal_state("2.1.0"), "orderId": "\U0001f69a"}
    payload = json.dumps(message).encode()  # ensure_ascii: "\ud83d\ude9a"
    assert b"\\ud83d\\ude9a" in payload
    assert parse("state", payload, version="2.1.0").orderId == "\U0001f69a"


def _nested(depth: int) -> bytes:
    """A minimal state with an AGV's own field: ``depth`` levels in all."""
    inner = "[" * (depth - 1) + "]" * (depth - 1)
    return _bytes(minimal_state("2.1.0"))[:-1] + f', "deep": {inner}}}'.encode()


def test_nesting_is_at_most_max_depth_levels():
    parse("state", _nested(MAX_DEPTH), version="2.1.0")
    assert _code(_nested(MAX_DEPTH + 1)) == "too_deep"
    assert _code(b"[" * 100_000 + b"]" * 100_000) == "too_deep"
    assert _code(b"{\"a\": " * 30_000 + b"1" + b"}" * 30_000) == "too_deep"
    assert _code(b"[" * 100_000) == "too_deep"


@pytest.mark.parametrize("payload", [b"[]", b"1", b'"state"', b"null", b"true", b"[{}]"])
def test_json_that_is_no_object_is_not_an_object(payload):
    assert _code(payload) == "not_an_object"


@pytest.mark.parametrize(("said", "expected"), [
    ("2.1.0", "2.0.0"), ("2.0.0", "2.1.0"), ("1.1.0", "2.1.0"), ("2.1", "2.1.0"),
    ("3.0.0", "2.1.0"), ("v2", "2.1.0"), ("", "2.1.0"),
])
def test_a_message_of_another_version_is_wrong_version(said, expected):
    assert _code(_bytes({**minimal_state(expected), "version": said}),
                 version=expected) == "wrong_version"


def test_a_patch_is_the_same_version_and_a_version_is_a_string():
    parse("state", _bytes({**minimal_state("2.0.0"), "version": "2.0.7"}), version="2.0.0")
    parse("state", _bytes(minimal_state("2.1.3")), version="2.1.3")
    assert _code(_bytes({**minimal_state("2.1.0"), "version": 2.1})) == "invalid_message"
    assert _code(_bytes({k: v for k, v in minimal_state("2.1.0").items()
                         if k != "version"})) == "invalid_message"


def test_a_topic_and_a_version_of_no_message():
    assert _code(_bytes(minimal_state("2.1.0")), kind="status") == "unknown_topic"
    assert _code(_bytes(minimal_state("2.1.0")), kind="State") == "unknown_topic"
    with pytest.raises(ValueError, match="1.1.0"):  # the caller's mistake, not the AGV's
        parse("state", _bytes(minimal_state("2.1.0")), version="1.1.0")


def test_numbers_out_of_float64_or_of_too_many_digits_are_invalid():
    big = _bytes(minimal_state("2.1.0")).replace(b'"batteryCharge": 20', b'"batteryCharge": 1e400')
    assert _code(big) == "invalid_message"
    long = _bytes(minimal_state("2.1.0")).replace(b'"orderUpdateId": 0',
                                                  b'"orderUpdateId": ' + b"9" * 5000)
    assert _code(long) == "invalid_message"
    # an AGV's own field may hold what it likes
    own = _bytes(minimal_state("2.1.0"))[:-1] + b', "own": 1e400}'
    parse("state", own, version="2.1.0")


def test_a_large_state_reads_well_within_the_bound_and_in_milliseconds():
    state = full_state("2.1.0")
    node, edge = state["nodeStates"][0], state["edgeStates"][0]
    state["nodeStates"] = [{**node, "nodeId": f"node-{i:04d}", "sequenceId": 2 * i}
                           for i in range(100)]
    state["edgeStates"] = [{**edge, "edgeId": f"edge-{i:04d}", "sequenceId": 2 * i + 1}
                           for i in range(99)]
    payload = _bytes(state)
    assert len(payload) < MAX_PAYLOAD / 4
    start = time.perf_counter()
    parsed = parse("state", payload, version="2.1.0")
    assert time.perf_counter() - start < 1.0  # about 10 ms
    assert len(parsed.nodeStates) == 100 and len(parsed.edgeStates) == 99


def test_a_message_of_many_errors_is_refused_as_fast_as_a_good_one_is_read():
    """Listing each of 255,000 errors would take seconds: the first few are listed."""
    message = minimal_state("2.1.0")
    message["nodeStates"] = [{}] * 85_000
    payload = json.dumps(message, separators=(",", ":")).encode()
    assert len(payload) <= MAX_PAYLOAD
    start = time.perf_counter()
    with pytest.raises(VdaMessageError) as info:
        parse("state", payload, version="2.1.0")
    assert time.perf_counter() - start < 2.0  # about 0.3 s
    assert info.value.code == "invalid_message"
    assert info.value.message.startswith("not a state message of version 2.1: "
                                         "nodeStates[0].nodeId: Field required; ")
    assert info.value.message.endswith("; 255000 errors in all")
    assert 3 <= len(info.value.details) <= 50


# -- (d) any bytes, any JSON: a message or VdaMessageError, nothing else ------------------
def _only_our_error(kind: str, payload: bytes, version: str) -> None:
    try:
        parsed = parse(kind, payload, version=version)
    except VdaMessageError as error:
        assert error.code in vda.CODES
    else:
        assert kind == type(parsed).TOPIC


TOPICS = st.sampled_from(vda.TOPICS)
VERSION = st.sampled_from(VERSIONS)
_scalars = (st.none() | st.booleans() | st.integers() | st.floats()
            | st.text(alphabet=st.characters(codec=None, exclude_categories=())))
JSON_VALUES = st.recursive(
    _scalars, lambda inner: st.lists(inner, max_size=4)
    | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=20)


@settings(max_examples=300, suppress_health_check=[HealthCheck.too_slow])
@given(TOPICS, st.binary(max_size=512), VERSION)
def test_any_bytes_are_a_message_or_vda_message_error(kind, payload, version):
    _only_our_error(kind, payload, version)


@settings(max_examples=200)
@given(TOPICS, JSON_VALUES, VERSION)
def test_any_json_is_a_message_or_vda_message_error(kind, value, version):
    _only_our_error(kind, json.dumps(value).encode("utf-8", "surrogatepass"), version)


def _paths(value: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    found = [path] if path else []
    children = (value.items() if isinstance(value, dict)
                else enumerate(value) if isinstance(value, list) else ())
    for key, child in children:
        found += _paths(child, (*path, key))
    return found


_EXAMPLES = [(kind, build) for kind, build in INBOUND.values()] + [
    ("order", lambda v: dump(team_member_order(v))),
    ("order", lambda v: dump(_with_2_1_fields(), v)),
    ("instantActions", lambda v: dump(instant_actions(v, "cancelOrder", "factsheetRequest")))]


@settings(max_examples=150, deadline=None)
@given(st.sampled_from(_EXAMPLES), VERSION, st.data())
def test_a_message_changed_anywhere_is_a_message_or_vda_message_error(example, version, data):
    kind, build = example
    message = build(version)
    for _ in range(data.draw(st.integers(1, 3))):
        paths = _paths(message)
        if not paths:
            break
        path = data.draw(st.sampled_from(paths))
        new = data.draw(st.just(_GONE) | JSON_VALUES)
        try:
            message = _mutated(message, path, new)
        except (KeyError, IndexError, TypeError):  # the path went with an earlier change
            continue
    _only_our_error(kind, json.dumps(message).encode("utf-8", "surrogatepass"), version)


# -- the package ---------------------------------------------------------------------------
def test_the_messages_import_without_the_http_stack():
    code = ("import sys, socm.service.vda.messages; "
            "print(' '.join(m for m in ('fastapi', 'starlette', 'uvicorn') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, timeout=120)
    assert done.stdout.split() == []
    assert Path(vda.__file__).is_relative_to(Path(socm.__file__).parent)


def test_every_public_name_is_there_and_every_code_said():
    assert sorted(vda.__all__) == sorted(set(vda.__all__))
    assert all(hasattr(vda, name) for name in vda.__all__)
    assert set(vda.CODES) == {"empty", "too_large", "malformed_json", "too_deep",
                              "not_an_object", "wrong_version", "invalid_message",
                              "unknown_topic", "not_in_version"}
    assert (vda.TOPIC_VERSION, vda.SUPPORTED_VERSIONS) == ("v2", VERSIONS)
