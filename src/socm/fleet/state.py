"""A robot's and a task's state, and the checks on what robots and tasks are given.

Robots have a status (``idle``, ``working``, ``charging``, ``error``,
``offline``: Open-RMF's names), a battery in [0, 1], an optional location
``{x, y}``, capabilities (weights, as in a scenario) and the time of their last
report. Where the fleet sent a robot (to a task, or ahead to wait for one) it
keeps the place and when the robot should be there, until the robot reports
a location of its own.

Tasks carry a :class:`~socm.Query`, a priority (higher first), an optional
earliest start, place and duration, labels, a requester, a policy and a
status: ``queued``, ``dispatched`` (assigned, not started), ``underway``,
``completed``, ``failed`` or ``canceled``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal, cast, get_args

from pydantic import ValidationError

from ..core.errors import InputError, Loc
from ..core.query import Query
from ..core.scenario import Action, VdaBinding
from .events import ENDINGS, Event, EventType, Location

__all__ = ["LOST", "OPEN", "ROBOT_STATUSES", "TASK_STATUSES", "OperatorState", "RobotState",
           "RobotStatus", "TaskState", "TaskStatus", "check_action", "check_actions",
           "check_battery", "check_duration", "check_location", "check_vda"]

RobotStatus = Literal["idle", "working", "charging", "error", "offline"]
TaskStatus = Literal["queued", "dispatched", "underway", "completed", "failed", "canceled"]
#: What an operator reads of a robot (:meth:`RobotState.state`): its reported status,
#: with ``working`` for one that holds a task and ``stale`` for one gone silent.
OperatorState = Literal["idle", "working", "charging", "error", "offline", "stale"]
ROBOT_STATUSES: tuple[RobotStatus, ...] = get_args(RobotStatus)
TASK_STATUSES: tuple[TaskStatus, ...] = get_args(TaskStatus)
#: Tasks not yet ended.
OPEN = ("queued", "dispatched", "underway")
#: Statuses in which a robot cannot keep a task.
LOST = ("error", "offline")
#: The longest a task may be said to take, in seconds (a year).
MAX_DURATION = 366 * 86400.0
#: Action types a robot may list (a VDA 5050 factsheet's ``agvActions``), at most.
MAX_ACTIONS = 1000


@dataclass
class RobotState:
    name: str
    capabilities: dict[str, float]
    status: str = "idle"
    battery: float | None = None
    location: Location | None = None
    last_report: float = 0.0
    task: str | None = None
    bound_for: Location | None = None  # where the fleet sent it, until it reports a location
    arrives: float = 0.0               # when it is there
    vda: dict[str, str] | None = None  # its VDA 5050 manufacturer and serialNumber
    actions: tuple[str, ...] | None = None  # the action types it can do (None: any)
    sent_at: float = 0.0  # when it was sent to bound_for (an older heartbeat keeps it)
    silenced: bool = False  # taken offline for its silence (not reported offline)

    def stale(self, now: float, timeout: float) -> bool:
        return now - self.last_report > timeout

    def state(self, now: float, timeout: float) -> OperatorState:
        """What an operator reads: ``error`` and ``offline`` as reported (a robot said
        to be offline is not also stale), ``stale`` while silent past ``timeout``
        (and still, once the fleet took it offline for it), else ``working`` while it
        holds a task (dispatched or underway), else its status."""
        silent = self.stale(now, timeout)
        if self.status == "offline" and self.silenced and silent:
            return "stale"
        if self.status in LOST:
            return cast(OperatorState, self.status)
        if silent:
            return "stale"
        if self.task is not None:
            return "working"
        return cast(OperatorState, self.status)

    def free(self, now: float, timeout: float) -> bool:
        """Idle, holding no task, and heard from lately: it can take a task."""
        return self.status == "idle" and self.task is None and not self.stale(now, timeout)

    def going(self, now: float, timeout: float) -> bool:
        """Neither down nor silent: a planner may plan for it."""
        return self.status not in LOST and not self.stale(now, timeout)

    def can(self, action: str) -> bool:
        """May it do a task of ``action`` (a type it lists, or it lists none)?"""
        return self.actions is None or action in self.actions


@dataclass
class TaskState:
    id: str
    number: int
    query: Query
    created: float
    priority: int = 0
    policy: str = "allocate"
    labels: list[str] = field(default_factory=list)
    requester: str | None = None
    request_id: str | None = None
    earliest_start: float | None = None
    location: Location | None = None
    duration: float | None = None
    action: dict[str, Any] | None = None  # what is done there (VDA 5050's shape)
    status: str = "queued"
    assigned_to: list[str] = field(default_factory=list)
    coverage: float | None = None
    missing: list[str] = field(default_factory=list)
    ranking: list[dict[str, Any]] = field(default_factory=list)
    eta: dict[str, float] = field(default_factory=dict)
    refused_by: list[str] = field(default_factory=list)  # robots that would not take it
    started: float | None = None
    finished: float | None = None
    reason: str = ""

    @classmethod
    def submitted(cls, event: Event) -> TaskState:
        """The task a ``task_submitted`` event creates."""
        d = event.data
        assert event.task is not None
        return cls(event.task, d["number"], Query.parse(d["query"]), event.time, d["priority"],
                   d["policy"], list(d["labels"]), d["requester"], d["request_id"],
                   d["earliest_start"], d.get("location"), d.get("duration"), d.get("action"),
                   reason=event.reason)

    @property
    def action_type(self) -> str:
        """The type of what is done there: VDA 5050's ``noop`` when none is said."""
        return str((self.action or {}).get("actionType", "noop"))

    @classmethod
    def replayed(cls, events: list[Event]) -> TaskState:
        """The task as its own events, oldest first, leave it (one no longer held in
        a fleet's memory, read back from a log)."""
        task = cls.submitted(events[0])
        for event in events[1:]:
            task.apply(event)
        return task

    def apply(self, event: Event) -> None:
        """This task's own part of a later event about it (the fleet does the rest)."""
        kind, data = event.type, event.data
        if kind == EventType.TASK_DISPATCHED:
            self.status, self.assigned_to = "dispatched", list(data["robots"])
            self.coverage, self.missing = data["coverage"], list(data["missing"])
            self.ranking = [dict(r) for r in data["ranking"]]
            self.eta = dict(data.get("eta", {}))
        elif kind == EventType.TASK_STARTED:
            self.status, self.started = "underway", event.time
        elif kind in ENDINGS:
            self.status, self.finished = kind.removeprefix("task_"), event.time
            if "missing" in data:
                self.missing = list(data["missing"])
        elif kind == EventType.TASK_REQUEUED:
            self.status, self.assigned_to, self.started, self.eta = "queued", [], None, {}
            if "refused_by" in data:
                self.refused_by.append(data["refused_by"])
        else:
            raise ValueError(f"not an event of a task's own: {kind!r}")
        self.reason = event.reason


def check_battery(value: object) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            0 <= value <= 1):
        raise InputError(f"battery must be a number in [0, 1], got {value!r}", ("battery",),
                         code="out_of_range")
    return float(value)


def check_location(value: object, loc: Loc = ("location",)) -> Location | None:
    if value is None:
        return None
    if not isinstance(value, dict) or set(value) - {"x", "y"} or not {"x", "y"} <= set(value):
        raise InputError("location must be {x, y}", loc, code="wrong_type")
    out: dict[str, float] = {}
    for k in ("x", "y"):
        v = value[k]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise InputError(f"location.{k} must be a finite number, got {v!r}",
                             (*loc, k), code="wrong_type")
        out[k] = float(v)
    return Location(x=out["x"], y=out["y"])


def check_duration(value: object) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            0 <= value <= MAX_DURATION):
        raise InputError(f"duration must be a number of seconds from 0 to {MAX_DURATION:g}, "
                         f"got {value!r}", ("duration",), code="out_of_range")
    return float(value)


def check_action(value: object) -> dict[str, Any]:
    """What is done at a task, in VDA 5050's shape (:class:`~socm.core.scenario.Action`)."""
    action: Action = _checked(Action, value, ("action",))
    return action.model_dump()


def check_vda(value: object) -> dict[str, str]:
    """Which VDA 5050 vehicle a robot is (:class:`~socm.core.scenario.VdaBinding`)."""
    binding: VdaBinding = _checked(VdaBinding, value, ("vda",))
    return binding.model_dump()


def check_actions(value: object) -> list[str]:
    """The action types a robot can do: distinct names, in the order given."""
    if isinstance(value, str | bytes) or not isinstance(value, list | tuple):
        raise InputError(f"actions must be a list of action types, got {value!r:.60}",
                         ("actions",), code="wrong_type")
    if len(value) > MAX_ACTIONS:
        raise InputError(f"at most {MAX_ACTIONS} action types", ("actions",),
                         code="too_large")
    for i, item in enumerate(value):
        if not isinstance(item, str) or not 0 < len(item) <= 200:
            raise InputError(f"an action type is a name of 1 to 200 characters, got "
                             f"{item!r:.60}", ("actions", i), code="wrong_type")
    return list(dict.fromkeys(value))


def _checked(model: type[Any], value: object, loc: Loc) -> Any:
    """``value`` validated by the pydantic ``model``: one located InputError if not."""
    try:
        return model.model_validate(value)
    except ValidationError as exc:
        first = exc.errors(include_url=False)[0]
        message = str(first["msg"])
        raise InputError(message[:1].lower() + message[1:], (*loc, *first["loc"]),
                         code="invalid_input") from None
