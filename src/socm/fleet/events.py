"""The fleet's events: what kinds there are (:class:`EventType`), what each carries
(one typed payload per kind), and the :class:`Event` itself.

Every change of a fleet is one event; replaying a fleet's events rebuilds it.
An event's ``data`` is plain JSON (what the database stores and the service
sends), typed here kind by kind; fields added since an event was first
written are optional, so old logs replay.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, NotRequired, TypedDict

__all__ = ["DECISIVE", "ENDINGS", "Event", "EventType", "Location"]


class EventType(StrEnum):
    ROBOT_REGISTERED = "robot_registered"
    ROBOT_REMOVED = "robot_removed"
    ROBOT_REPORTED = "robot_reported"
    ROBOT_SENT = "robot_sent"
    TASK_SUBMITTED = "task_submitted"
    TASK_DISPATCHED = "task_dispatched"
    TASK_STARTED = "task_started"
    TASK_COMPLETED = "task_completed"
    TASK_FAILED = "task_failed"
    TASK_CANCELED = "task_canceled"
    TASK_REQUEUED = "task_requeued"
    MODEL_CHANGED = "model_changed"
    PLANNER_CHANGED = "planner_changed"


#: A task's endings.
ENDINGS = frozenset({EventType.TASK_COMPLETED, EventType.TASK_FAILED, EventType.TASK_CANCELED})
#: Events after which a planner may decide otherwise (a robot's report counts when it
#: changes the robot's status or capabilities: see ``Fleet.apply``).
DECISIVE = frozenset({EventType.ROBOT_REGISTERED, EventType.ROBOT_REMOVED,
                      EventType.TASK_SUBMITTED, EventType.TASK_REQUEUED,
                      EventType.MODEL_CHANGED, EventType.PLANNER_CHANGED} | ENDINGS)


class Location(TypedDict):
    x: float
    y: float


class RobotRegistered(TypedDict):
    capabilities: dict[str, float]
    status: str
    battery: float | None
    location: Location | None
    vda: NotRequired[dict[str, str]]  # a vehicle on a VDA 5050 network


class RobotReported(TypedDict, total=False):
    """Only what changed."""

    status: str
    battery: float
    location: Location
    capabilities: dict[str, float]
    actions: list[str] | None  # the action types it can do (None: any)


class RobotSent(TypedDict):
    """Sent ahead to a task's place (``location``, if known), there at ``eta``."""

    task: str
    location: Location | None
    eta: float


class TaskSubmitted(TypedDict):
    number: int
    query: dict[str, Any]
    priority: int
    policy: str
    labels: list[str]
    requester: str | None
    request_id: str | None
    earliest_start: float | None
    location: NotRequired[Location | None]
    duration: NotRequired[float | None]
    action: NotRequired[dict[str, Any]]  # what is done there, in VDA 5050's shape


class TaskDispatched(TypedDict):
    robots: list[str]
    coverage: float
    missing: list[str]
    ranking: list[dict[str, Any]]
    eta: NotRequired[dict[str, float]]  # when each robot is expected at the task


class TaskFailed(TypedDict, total=False):
    missing: list[str]  # when refused: what no robot of the fleet has


class ModelChanged(TypedDict):
    model_id: int | None
    tasks: int
    features: int


class PlannerChanged(TypedDict):
    planner: str


@dataclass(frozen=True)
class Event:
    """One change: its ``type``, when, to which robot and task, why, and what
    (``data``: the payload of its type, above). ``seq`` is set where events are
    stored (``None`` before)."""

    type: EventType
    time: float
    robot: str | None = None
    task: str | None = None
    reason: str = ""
    data: dict[str, Any] = field(default_factory=dict)
    seq: int | None = None
