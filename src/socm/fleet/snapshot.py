"""A fleet's state as plain data, and a fleet made from it: a store's snapshot.

The event log stays the source of truth: :func:`take` writes down what replaying the
log up to ``fleet.seq`` left in memory (robots, the tasks held, request ids, the
order the ended ones leave in, the planner's name), and :func:`restore` gives a new
fleet that state, so replaying only the events after it gives the fleet the
whole log gives (a property test holds it to that). Kept out of it: what is
derived (the queue, the idle robots, the tasks not to start yet, rebuilt here),
caches (allocations, the live model), and what the planner keeps (a restored
fleet's planner starts fresh, as after any rebuild).
"""

from __future__ import annotations

import heapq
from typing import TYPE_CHECKING, Any

from ..core.query import Query
from ..planners import make_planner
from .state import RobotState, TaskState

if TYPE_CHECKING:
    from .fleet import Fleet

__all__ = ["VERSION", "restore", "take"]

#: The snapshot format's version: a snapshot of another is not read (the log is).
VERSION = 2


def take(fleet: Fleet) -> dict[str, Any]:
    """``fleet``'s state as JSON-ready data (copies: the fleet may change after)."""
    return {
        "version": VERSION,
        "seq": fleet.seq,
        "last_number": fleet.last_number,
        "planner": fleet.planner_name,
        "robots": [_robot(r) for r in fleet.robots.values()],
        "tasks": [_task(t) for t in fleet.tasks.values()],
        "by_request": dict(fleet.by_request),
        "finished": list(fleet.retention.finished),
        "forgot_requests": fleet.retention.forgot_requests,
    }


def restore(fleet: Fleet, data: dict[str, Any]) -> None:
    """Give ``fleet`` (new, holding nothing) the state ``data`` (:func:`take`'s)."""
    if data.get("version") not in (1, VERSION):  # (1: before sent_at, taken as 0)
        raise ValueError(f"a snapshot of version {data.get('version')!r}, not {VERSION}")
    fleet.seq, fleet.last_number = int(data["seq"]), int(data["last_number"])
    if data["planner"] is not None and data["planner"] != fleet.planner_name:
        fleet.planner = make_planner(data["planner"], live=True)
    fleet.fresh_planner = True
    for r in data["robots"]:
        fleet.robots[r["name"]] = RobotState(
            r["name"], dict(r["capabilities"]), r["status"], r["battery"], r["location"],
            r["last_report"], r["task"], r["bound_for"], r["arrives"], r["vda"],
            None if r["actions"] is None else tuple(r["actions"]), sent_at=r.get("sent_at", 0.0),
            silenced=r.get("silenced", False))
    for t in data["tasks"]:
        task = TaskState(**{**t, "query": Query.parse(t["query"])})
        fleet.tasks[task.id] = task
        if task.status == "queued":
            fleet._queued[task.id] = task
            if task.earliest_start is not None:  # (decide lets out those due)
                heapq.heappush(fleet._later, (task.earliest_start, task.number, task.id))
    fleet.by_request.update(data["by_request"])
    fleet.retention.finished.extend(data["finished"])
    fleet.retention.forgot_requests = bool(data["forgot_requests"])
    for name, robot in fleet.robots.items():
        if robot.status == "idle" and robot.task is None:
            fleet._idle.add(name)
    fleet._fleet_changed()
    fleet._changed = True  # (a restored fleet decides once, as one replayed would)


def _robot(r: RobotState) -> dict[str, Any]:
    return {"name": r.name, "capabilities": dict(r.capabilities), "status": r.status,
            "battery": r.battery, "location": _copy(r.location),
            "last_report": r.last_report, "task": r.task, "bound_for": _copy(r.bound_for),
            "arrives": r.arrives, "sent_at": r.sent_at, "silenced": r.silenced,
            "vda": _copy(r.vda),
            "actions": None if r.actions is None else list(r.actions)}


def _task(t: TaskState) -> dict[str, Any]:
    return {"id": t.id, "number": t.number, "query": t.query.to_dict(), "created": t.created,
            "priority": t.priority, "policy": t.policy, "labels": list(t.labels),
            "requester": t.requester, "request_id": t.request_id,
            "earliest_start": t.earliest_start, "location": _copy(t.location),
            "duration": t.duration, "action": _copy(t.action), "status": t.status,
            "assigned_to": list(t.assigned_to), "coverage": t.coverage,
            "missing": list(t.missing), "ranking": [dict(r) for r in t.ranking],
            "eta": dict(t.eta), "refused_by": list(t.refused_by), "started": t.started,
            "finished": t.finished, "reason": t.reason}


def _copy(value: Any) -> Any:
    return None if value is None else dict(value)
