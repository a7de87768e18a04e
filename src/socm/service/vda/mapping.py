"""What socm's robots and tasks are in VDA 5050 terms, both ways: pure functions on
JSON-shaped messages (validated by :mod:`socm.service.vda.messages` before they
come here).

- A vehicle's **state** is a robot's report (:func:`state_report`): a battery of
  ``batteryState.batteryCharge`` percent, the location ``agvPosition`` (once it is
  initialised), and a status: ``error`` with a FATAL error, ``offline`` in an
  operating mode other than AUTOMATIC or SEMIAUTOMATIC (not available to a master
  control), ``charging`` while it charges, else ``idle`` (a robot holding a task is
  working whatever it reports: the fleet knows it holds one).
- A **task** given to a vehicle is an order (:func:`order`): ``orderId`` the task's
  id, ``orderUpdateId`` 0; one released node where the vehicle is (its
  ``lastNodeId``, or a node of the task's own there when it has none; at its
  position, on its map) with the task's action, or, when the task has a
  location, that node, one released edge and a second node at the location
  carrying the action. A team's members get an order each, naming the task.
- The order's **progress** is the task's (:func:`progress`): the action RUNNING ->
  started, FINISHED -> completed, FAILED -> failed with the vehicle's
  ``resultDescription``; an error naming the order (its ``orderId``, or the
  ``headerId`` it was sent with on the ``order`` topic: how vehicles report a
  rejection, VDA 5050 6.6.4 and 8.1) -> rejected.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Progress", "StateReport", "cancel_order", "factsheet_request", "order",
           "progress", "state_report"]

_AVAILABLE = frozenset({"AUTOMATIC", "SEMIAUTOMATIC"})
#: The map socm's own nodes are on when neither the task nor the vehicle says one.
DEFAULT_MAP = "socm"


@dataclass(frozen=True)
class StateReport:
    """What a state message tells the fleet of its robot."""

    status: str
    battery: float | None
    location: dict[str, float] | None
    why: str                       # for the robot's event: what made the status
    last_node: str                 # where an order to it must start
    map_id: str | None


def state_report(state: Mapping[str, Any]) -> StateReport:
    fatal = [e for e in state.get("errors", []) if e.get("errorLevel") == "FATAL"]
    mode = state.get("operatingMode", "AUTOMATIC")
    battery = state.get("batteryState") or {}
    if fatal:
        first = fatal[0]
        status = "error"
        why = f"FATAL {first.get('errorType', 'error')}: {first.get('errorDescription', '')}"
    elif mode not in _AVAILABLE:
        status, why = "offline", f"operating mode {mode}"
    elif battery.get("charging"):
        status, why = "charging", "charging"
    else:
        status, why = "idle", "reported"
    charge = battery.get("batteryCharge")
    position = state.get("agvPosition") or {}
    location = ({"x": float(position["x"]), "y": float(position["y"])}
                if position.get("positionInitialized") and "x" in position else None)
    return StateReport(status, None if charge is None else min(1.0, max(0.0, charge / 100)),
                       location, why.strip().rstrip(":"), str(state.get("lastNodeId", "")),
                       position.get("mapId"))


def _action(task_id: str, action: Mapping[str, Any] | None, n: int = 0) -> dict[str, Any]:
    said = dict(action or {"actionType": "noop"})
    out: dict[str, Any] = {"actionType": said["actionType"], "actionId": f"{task_id}-a{n}",
                           "blockingType": said.get("blockingType", "HARD")}
    if said.get("actionParameters"):
        out["actionParameters"] = [dict(p) for p in said["actionParameters"]]
    return out


def order(task_id: str, action: Mapping[str, Any] | None, last_node: str,
          location: Mapping[str, float] | None = None, map_id: str | None = None,
          here: Mapping[str, float] | None = None) -> dict[str, Any]:
    """The order (without its header) that gives the task ``task_id`` to a vehicle whose
    last node is ``last_node`` (``""``: none yet) and which stands at ``here``."""
    start: dict[str, Any] = {"nodeId": last_node or f"{task_id}-start", "sequenceId": 0,
                             "released": True, "actions": []}
    if here is not None:
        start["nodePosition"] = {"x": float(here["x"]), "y": float(here["y"]),
                                 "mapId": map_id or DEFAULT_MAP}
    if location is None:
        start["actions"] = [_action(task_id, action)]
        return {"orderId": task_id, "orderUpdateId": 0, "nodes": [start], "edges": []}
    goal = {"nodeId": f"{task_id}-node", "sequenceId": 2, "released": True,
            "nodePosition": {"x": float(location["x"]), "y": float(location["y"]),
                             "mapId": map_id or DEFAULT_MAP},
            "actions": [_action(task_id, action)]}
    edge = {"edgeId": f"{task_id}-edge", "sequenceId": 1, "released": True,
            "startNodeId": start["nodeId"], "endNodeId": goal["nodeId"], "actions": []}
    return {"orderId": task_id, "orderUpdateId": 0, "nodes": [start, goal], "edges": [edge]}


def _instant(kind: str, action_id: str) -> dict[str, Any]:
    return {"actions": [{"actionType": kind, "actionId": action_id, "blockingType": "NONE"}]}


def cancel_order(task_id: str, n: int = 0) -> dict[str, Any]:
    """The instant actions (without their header) that cancel the order of ``task_id``."""
    return _instant("cancelOrder", f"{task_id}-cancel{n}")


def factsheet_request(n: int) -> dict[str, Any]:
    return _instant("factsheetRequest", f"socm-factsheet-{n}")


@dataclass(frozen=True)
class Progress:
    """An order's progress as a vehicle reports it: ``kind`` one of ``running``,
    ``finished``, ``failed``, ``rejected``, ``canceled`` (its cancelOrder FINISHED), or
    ``None`` (nothing new to say); ``why`` the vehicle's words."""

    kind: str | None
    why: str = ""
    actions: dict[str, str] = field(default_factory=dict)  # actionId -> its status


def progress(state: Mapping[str, Any], task_id: str, sent_as: int | None = None
             ) -> Progress:
    """How the vehicle's order of ``task_id`` stands (``sent_as``: the headerId it was
    sent with)."""
    for error in state.get("errors", []):
        refs = {r.get("referenceKey"): r.get("referenceValue")
                for r in error.get("errorReferences", []) or []}
        by_header = (sent_as is not None and refs.get("headerId") == str(sent_as)
                     and refs.get("topic", "order") == "order")
        if state.get("orderId") != task_id and (refs.get("orderId") == task_id or by_header):
            return Progress("rejected", f"{error.get('errorType', 'error')}: "
                                        f"{error.get('errorDescription', '')}".rstrip(": "))
    statuses = {a.get("actionId"): a for a in state.get("actionStates", [])}
    cancel = [a for i, a in statuses.items()
              if isinstance(i, str) and i.startswith(f"{task_id}-cancel")]
    if any(a.get("actionStatus") == "FINISHED" for a in cancel):
        return Progress("canceled")
    mine = statuses.get(f"{task_id}-a0")
    if mine is None or state.get("orderId") != task_id:
        return Progress(None)
    status = mine.get("actionStatus")
    why = str(mine.get("resultDescription") or "")
    if status == "FAILED":
        return Progress("failed", why or "the vehicle's action failed")
    if status == "FINISHED":
        return Progress("finished", why)
    if status in ("RUNNING", "PAUSED", "INITIALIZING"):
        return Progress("running", why)
    return Progress(None)
