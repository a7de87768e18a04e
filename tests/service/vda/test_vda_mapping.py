"""socm's robots and tasks in VDA 5050 terms: states as reports, tasks as orders, action
states as progress, factsheets as capabilities; hand-made messages, exact answers."""

from __future__ import annotations

import pytest

from socm import InputError
from socm.service.vda import mapping
from socm.service.vda.capabilities import CapabilityRules


def state(**given):
    base = {"orderId": "", "orderUpdateId": 0, "lastNodeId": "n1", "lastNodeSequenceId": 0,
            "driving": False, "operatingMode": "AUTOMATIC", "nodeStates": [],
            "edgeStates": [], "actionStates": [], "errors": [],
            "batteryState": {"batteryCharge": 80.0, "charging": False},
            "safetyState": {"eStop": "NONE", "fieldViolation": False}}
    return {**base, **given}


def test_a_state_is_a_report_of_status_battery_and_location():
    report = mapping.state_report(state(agvPosition={"x": 1.5, "y": -2.0, "theta": 0.0,
                                                     "mapId": "hall", "positionInitialized":
                                                         True}))
    assert (report.status, report.battery, report.location) == ("idle", 0.8,
                                                                {"x": 1.5, "y": -2.0})
    assert (report.last_node, report.map_id) == ("n1", "hall")
    fatal = mapping.state_report(state(errors=[
        {"errorType": "laser", "errorLevel": "WARNING"},
        {"errorType": "motor", "errorLevel": "FATAL", "errorDescription": "overheated"}]))
    assert (fatal.status, fatal.why) == ("error", "FATAL motor: overheated")
    assert mapping.state_report(state(operatingMode="MANUAL")).status == "offline"
    assert mapping.state_report(state(operatingMode="SEMIAUTOMATIC")).status == "idle"
    charging = mapping.state_report(state(batteryState={"batteryCharge": 12.5,
                                                        "charging": True}))
    assert (charging.status, charging.battery) == ("charging", 0.125)
    lost = mapping.state_report(state(agvPosition={"x": 1, "y": 2, "theta": 0, "mapId": "m",
                                                   "positionInitialized": False}))
    assert lost.location is None


def test_a_task_is_an_order_of_one_node_or_two_and_an_edge():
    here = mapping.order("task-3", None, "n1")
    assert here == {"orderId": "task-3", "orderUpdateId": 0, "edges": [], "nodes": [
        {"nodeId": "n1", "sequenceId": 0, "released": True, "actions": [
            {"actionType": "noop", "actionId": "task-3-a0", "blockingType": "HARD"}]}]}
    fresh = mapping.order("task-3", None, "", None, "hall", {"x": 1.0, "y": 2.0})["nodes"][0]
    assert (fresh["nodeId"], fresh["nodePosition"]) == ("task-3-start",
                                                        {"x": 1.0, "y": 2.0, "mapId": "hall"})
    action = {"actionType": "pick", "blockingType": "SOFT",
              "actionParameters": [{"key": "load", "value": "box"}]}
    there = mapping.order("task-4", action, "n1", {"x": 3.0, "y": 4.0}, "hall")
    assert [n["sequenceId"] for n in there["nodes"]] == [0, 2]
    assert there["edges"] == [{"edgeId": "task-4-edge", "sequenceId": 1, "released": True,
                               "startNodeId": "n1", "endNodeId": "task-4-node",
                               "actions": []}]
    goal = there["nodes"][1]
    assert goal["nodePosition"] == {"x": 3.0, "y": 4.0, "mapId": "hall"}
    assert goal["actions"] == [{"actionType": "pick", "actionId": "task-4-a0",
                                "blockingType": "SOFT",
                                "actionParameters": [{"key": "load", "value": "box"}]}]
    assert there["nodes"][0]["actions"] == []
    cancel = mapping.cancel_order("task-4", 2)["actions"]
    assert cancel == [{"actionType": "cancelOrder", "actionId": "task-4-cancel2",
                       "blockingType": "NONE"}]


@pytest.mark.parametrize(("given", "kind", "why"), [
    ({"orderId": "task-4", "actionStates": [{"actionId": "task-4-a0",
                                             "actionStatus": "RUNNING"}]}, "running", ""),
    ({"orderId": "task-4", "actionStates": [{"actionId": "task-4-a0",
                                             "actionStatus": "FINISHED",
                                             "resultDescription": "picked"}]},
     "finished", "picked"),
    ({"orderId": "task-4", "actionStates": [{"actionId": "task-4-a0",
                                             "actionStatus": "FAILED",
                                             "resultDescription": "no box"}]},
     "failed", "no box"),
    ({"orderId": "task-4", "actionStates": [{"actionId": "task-4-a0",
                                             "actionStatus": "WAITING"}]}, None, ""),
    ({"orderId": "task-1", "actionStates": [{"actionId": "task-4-a0",
                                             "actionStatus": "FINISHED"}]}, None, ""),
    ({"errors": [{"errorType": "orderError", "errorLevel": "WARNING",
                  "errorDescription": "unknown action",
                  "errorReferences": [{"referenceKey": "orderId",
                                       "referenceValue": "task-4"}]}]},
     "rejected", "orderError: unknown action"),
    ({"errors": [{"errorType": "validationError", "errorLevel": "WARNING",
                  "errorDescription": "bad node",
                  "errorReferences": [{"referenceKey": "headerId", "referenceValue": "7"},
                                      {"referenceKey": "topic", "referenceValue": "order"}]}]},
     "rejected", "validationError: bad node"),
    ({"errors": [{"errorType": "validationError", "errorLevel": "WARNING",
                  "errorReferences": [{"referenceKey": "headerId", "referenceValue": "6"},
                                      {"referenceKey": "topic", "referenceValue": "order"}]}]},
     None, ""),
    ({"actionStates": [{"actionId": "task-4-cancel0", "actionStatus": "FINISHED"}]},
     "canceled", ""),
])
def test_an_order_s_progress_is_the_task_s(given, kind, why):
    step = mapping.progress(state(**given), "task-4", sent_as=7)
    assert (step.kind, step.why) == (kind, why)


def test_capability_rules_give_the_features_a_factsheet_says():
    features = ["Arm", "Fast", "Mobile", "Lift", "Pallet"]
    rules = CapabilityRules.parse({"rules": [
        {"when": {"actionType": "pick"}, "give": ["Arm"]},
        {"when": {"agvClass": "FORKLIFT"}, "give": {"Lift": 0.5}},
        {"when": {"agvClass": "CARRIER"}, "give": {"Lift": 1.0}},
        {"when": {"navigationType": "AUTONOMOUS"}, "give": ["Mobile"]},
        {"when": {"loadType": "EPAL"}, "give": {"Pallet": 0.25}},
        {"when": {"speedMax": {"at_least": 1.5}}, "give": ["Fast"]},
        {"when": {"speedMax": {"at_most": 0.5}}, "give": {"Pallet": 0.75}},
    ]}, features)
    factsheet = {"protocolFeatures": {"agvActions": [{"actionType": "pick"}]},
                 "typeSpecification": {"agvClass": "FORKLIFT",
                                       "navigationTypes": ["AUTONOMOUS"]},
                 "loadSpecification": {"loadSets": [{"setName": "a", "loadType": "EPAL"}]},
                 "physicalParameters": {"speedMax": 1.5}}
    assert rules.capabilities(factsheet) == {"Arm": 1.0, "Lift": 0.5, "Mobile": 1.0,
                                             "Pallet": 0.25, "Fast": 1.0}
    assert rules.capabilities({}) == {}
    slow = {**factsheet, "physicalParameters": {"speedMax": 0.4}}
    assert rules.capabilities(slow)["Pallet"] == 0.75  # the larger weight of two rules


@pytest.mark.parametrize(("data", "loc", "code"), [
    ([], (), "invalid_input"),
    ({"rules": {}}, ("rules",), "wrong_type"),
    ({"rules": [{"when": {"actionType": "pick"}}]}, ("rules", 0), "invalid_input"),
    ({"rules": [{"when": {"x": 1}, "give": ["Arm"]}]}, ("rules", 0, "when", "x"),
     "unknown_field"),
    ({"rules": [{"when": {"agvClass": "A", "loadType": "B"}, "give": ["Arm"]}]},
     ("rules", 0, "when"), "invalid_input"),
    ({"rules": [{"when": {"agvClass": 3}, "give": ["Arm"]}]}, ("rules", 0, "when", "agvClass"),
     "wrong_type"),
    ({"rules": [{"when": {"agvClass": "A"}, "give": ["Wings"]}]}, ("rules", 0, "give", 0),
     "unknown_feature"),
    ({"rules": [{"when": {"speedMax": {"at_least": "fast"}}, "give": ["Arm"]}]},
     ("rules", 0, "when", "speedMax", "at_least"), "wrong_type"),
    ({"rules": [{"when": {"speedMax": {"over": 1}}, "give": ["Arm"]}]},
     ("rules", 0, "when", "speedMax"), "invalid_input"),
])
def test_a_bad_rule_file_is_one_located_error(data, loc, code):
    with pytest.raises(InputError) as caught:
        CapabilityRules.parse(data, ["Arm"], "caps.yaml")
    assert (caught.value.code, caught.value.loc) == (code, loc)
    assert str(caught.value).startswith("caps.yaml:")
