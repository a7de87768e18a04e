"""Request and response bodies: the HTTP API's shapes, apart from the fleet's types.

Requests forbid unknown fields and bound every size (names 200 characters,
feature lists 1,000 items, labels 32); the fleet then checks names against
the model as the command line does (:mod:`socm.core.query`). Field names
follow Open-RMF's task and robot states where they overlap.
"""

from __future__ import annotations

from typing import Annotated, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field

from ..core.allocation import POLICIES
from ..core.query import Query
from ..core.scenario import Action, VdaBinding
from ..fleet import Event, OperatorState, RobotState, RobotStatus, TaskState, TaskStatus
from ..fleet.state import MAX_DURATION

__all__ = ["ErrorOut", "EventOut", "FailIn", "ModelOut", "PlannerIn", "PlannerOut", "RobotIn",
           "RobotOut", "RobotStateIn", "TaskIn", "TaskOut", "VdaOut", "VehicleOut", "event_out",
           "robot_out", "task_out"]

MAX_FEATURES = 1000
Name = Annotated[str, Field(min_length=1, max_length=200)]
Weight = Annotated[float, Field(ge=0, le=1)]
# Weights are checked by the core (socm.core.names), with its codes and locations.
FeatureSet = (Annotated[list[Name], Field(max_length=MAX_FEATURES)]
              | Annotated[dict[Name, float], Field(max_length=MAX_FEATURES)])
Millis = Annotated[int, Field(ge=0, le=2**53)]
#: A task's policy: the core's POLICIES, as a type (checked against them at import).
Policy = Literal["allocate", "refuse", "coalition"]
if get_args(Policy) != POLICIES:
    raise RuntimeError(f"schemas.Policy {get_args(Policy)} differs from POLICIES {POLICIES}")


class _In(BaseModel):
    # strict: no booleans read as numbers, no numbers as strings (what the schema says)
    model_config = ConfigDict(extra="forbid", strict=True)


class Location(_In):
    x: Annotated[float, Field(allow_inf_nan=False)]
    y: Annotated[float, Field(allow_inf_nan=False)]


class RobotIn(_In):
    name: Name
    capabilities: FeatureSet
    location: Location | None = None
    battery: Weight | None = None
    status: RobotStatus = "idle"
    vda: VdaBinding | None = Field(None, description="the vehicle it is on a VDA 5050 network")


class RobotStateIn(_In):
    status: RobotStatus
    battery: Weight | None = None
    location: Location | None = None
    capabilities: FeatureSet | None = None


class QueryIn(_In):
    """Exactly one of ``task``, ``symbol``, ``requires`` or ``cue``."""

    task: Name | None = None
    symbol: Name | None = None
    requires: FeatureSet | None = None
    cue: FeatureSet | None = None
    policy: Policy = "allocate"

    def query(self) -> Query:
        return Query.of(task=self.task, symbol=self.symbol, requires=self.requires,
                        cue=self.cue, loc=("body",))


class TaskIn(QueryIn):
    """A task: its query, and how it is to be served."""

    request_id: Name | None = None
    priority: Annotated[int, Field(ge=-1_000_000, le=1_000_000)] = 0
    labels: Annotated[list[Annotated[str, Field(max_length=200)]], Field(max_length=32)] = []
    unix_millis_earliest_start_time: Millis | None = None
    location: Location | None = None
    duration: Annotated[float, Field(ge=0, le=MAX_DURATION, allow_inf_nan=False,
                                     description="its expected duration, seconds")] | None = None
    action: Action | None = Field(None, description="what is done there, in VDA 5050's shape "
                                                    "(default: the learned task's, or noop)")


class FailIn(_In):
    reason: Annotated[str, Field(max_length=1000)] = ""


class ErrorOut(BaseModel):
    code: str
    loc: list[str | int]
    message: str


class LocationOut(BaseModel):
    x: float
    y: float


class RobotOut(BaseModel):
    name: str
    status: RobotStatus  # as it reported
    state: OperatorState = Field(description="what an operator reads: offline and error "
                                             "as reported, else stale when silent past the "
                                             "heartbeat timeout, else working while it "
                                             "holds a task, else its status")
    battery: float | None
    location: LocationOut | None
    capabilities: dict[str, float]
    task_id: str | None
    unix_millis_time: int
    stale: bool
    vda: dict[str, str] | None = None  # {manufacturer, serialNumber}
    actions: list[str] | None = None   # the action types it can do (None: any)


def robot_out(robot: RobotState, now: float, timeout: float) -> dict:
    """A robot as the service answers it (:class:`RobotOut`)."""
    return {"name": robot.name, "status": robot.status,
            "state": robot.state(now, timeout), "battery": robot.battery,
            "location": robot.location, "capabilities": dict(robot.capabilities),
            "task_id": robot.task, "unix_millis_time": _millis(robot.last_report),
            "stale": robot.stale(now, timeout), "vda": robot.vda,
            "actions": None if robot.actions is None else list(robot.actions)}


class Booking(BaseModel):
    id: str
    request_id: str | None
    unix_millis_request_time: int
    unix_millis_earliest_start_time: int | None
    priority: int
    labels: list[str]
    requester: str | None


class RankedRobot(BaseModel):
    robot: str
    distance: float
    coverage: float
    reason: str | None = None  # why it may not take the task whatever it covers


class TaskOut(BaseModel):
    """A task (field names as Open-RMF's task state where they overlap)."""

    booking: Booking
    query: dict
    policy: str
    status: TaskStatus
    assigned_to: list[str]
    coverage: float | None
    missing: list[str]
    ranking: list[RankedRobot]
    location: LocationOut | None
    duration: float | None
    action: dict | None  # what is done there (VDA 5050's shape; none: noop)
    eta: dict[str, int]  # when each robot is expected at the task
    unix_millis_start_time: int | None
    unix_millis_finish_time: int | None
    reason: str


def task_out(task: TaskState) -> dict:
    """A task as the service answers it (:class:`TaskOut`)."""
    return {
        "booking": {"id": task.id, "request_id": task.request_id,
                    "unix_millis_request_time": _millis(task.created),
                    "unix_millis_earliest_start_time": _millis(task.earliest_start),
                    "priority": task.priority, "labels": list(task.labels),
                    "requester": task.requester},
        "query": task.query.to_dict(),
        "policy": task.policy,
        "status": task.status,
        "assigned_to": list(task.assigned_to),
        "coverage": task.coverage,
        "missing": list(task.missing),
        "ranking": [dict(r) for r in task.ranking],
        "location": task.location,
        "duration": task.duration,
        "action": task.action,
        "eta": {n: _millis(t) for n, t in task.eta.items()},
        "unix_millis_start_time": _millis(task.started),
        "unix_millis_finish_time": _millis(task.finished),
        "reason": task.reason,
    }


class EventOut(BaseModel):
    seq: int
    type: str
    unix_millis_time: int
    robot: str | None
    task: str | None
    reason: str
    data: dict


def event_out(event: Event) -> dict:
    """An event as the service streams it (:class:`EventOut`)."""
    return {"type": str(event.type), "robot": event.robot, "task": event.task,
            "reason": event.reason, "data": event.data, "seq": event.seq,
            "unix_millis_time": _millis(event.time)}


def _millis(t: float | None) -> int | None:
    return None if t is None else int(round(t * 1000))


class VehicleOut(BaseModel):
    """A vehicle on the VDA 5050 network, as the session last saw it."""

    manufacturer: str
    serialNumber: str  # noqa: N815 (VDA 5050's name)
    robot: str | None  # the robot it is (None: unbound, no work)
    connection: str    # ONLINE, OFFLINE, CONNECTIONBROKEN (or UNKNOWN)
    last_seen: float
    factsheet: bool    # has it sent one?


class VdaOut(BaseModel):
    session: Literal["live", "lost", "none"]
    leader: str | None  # HOST:PID of the process that holds the session
    updated: int | None
    received: int
    dropped: dict[str, int]  # messages dropped, by why (docs: the README's table)
    vehicles: list[VehicleOut]


class PlannerIn(_In):
    planner: Name


class PlannerOut(BaseModel):
    """The planner that decides, and those that could (one that runs a live fleet)."""

    planner: str
    planners: list[str]


class Unit(BaseModel):
    task: str
    robot: str | None
    robot_distance: float | None  # from the unit to its domain's robot


class ModelOut(BaseModel):
    """What a dashboard needs to draw the map: the lattice, each unit's contextual
    label (Fig. 4) and domain (Fig. 5), the tasks' BMUs (Fig. 2)."""

    model_id: int | None
    format: str
    params: dict
    features: list[str]
    tasks: list[str]
    robots: list[str]
    rows: int
    cols: int
    units: list[Unit]
    task_bmus: dict[str, list[int]]
    quantization_error: float | None


class AllocationOut(BaseModel):
    """The map's answer to a query, on the live fleet (nothing is dispatched)."""

    robot: str | None
    bmu: list[int]
    nearest_task: str
    distance: float
    covered: list[str]
    missing: list[str]
    feasible: bool
    ranking: list[RankedRobot]
    method: str
    policy: str
    given: dict[str, float]
    recalled: dict[str, float]
    coverage: float
    team: list[str]
    uncovered: list[str]
    nobody_has: list[str]
    confidence: float | None = None
    candidates: list[dict] | None = None
    likely: dict[str, float] | None = None


class CallerOut(BaseModel):
    """Who the token is: what a client enables."""

    name: str
    role: Literal["viewer", "operator", "admin", "robot"]
    robot: str | None
