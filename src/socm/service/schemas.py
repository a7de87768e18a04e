"""Request and response bodies: the HTTP API's shapes, apart from the fleet's types.

Requests forbid unknown fields and bound every size (names 200 characters,
feature lists 1,000 items, labels 32); the fleet then checks names against
the model as the command line does (:mod:`socm.core.query`). Field names
follow Open-RMF's task and robot states where they overlap.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from ..core.query import Query
from ..fleet import ROBOT_STATUSES, TASK_STATUSES

__all__ = ["ErrorOut", "EventOut", "FailIn", "ModelOut", "RobotIn", "RobotOut",
           "RobotStateIn", "TaskIn", "TaskOut"]

MAX_FEATURES = 1000
Name = Annotated[str, Field(min_length=1, max_length=200)]
Weight = Annotated[float, Field(ge=0, le=1)]
# Weights are checked by the core (socm.core.names), with its codes and locations.
FeatureSet = (Annotated[list[Name], Field(max_length=MAX_FEATURES)]
              | Annotated[dict[Name, float], Field(max_length=MAX_FEATURES)])
RobotStatus = Literal[ROBOT_STATUSES]
TaskStatus = Literal[TASK_STATUSES]
Millis = Annotated[int, Field(ge=0, le=2**53)]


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
    policy: Literal["allocate", "refuse", "coalition"] = "allocate"

    def query(self) -> Query:
        return Query.of(task=self.task, symbol=self.symbol, requires=self.requires,
                        cue=self.cue, loc=("body",))


class TaskIn(QueryIn):
    """A task: its query, and how it is to be served."""

    request_id: Name | None = None
    priority: Annotated[int, Field(ge=-1_000_000, le=1_000_000)] = 0
    labels: Annotated[list[Annotated[str, Field(max_length=200)]], Field(max_length=32)] = []
    unix_millis_earliest_start_time: Millis | None = None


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
    status: RobotStatus
    battery: float | None
    location: LocationOut | None
    capabilities: dict[str, float]
    task_id: str | None
    unix_millis_time: int
    stale: bool


class Booking(BaseModel):
    id: str
    request_id: str | None
    unix_millis_request_time: int
    unix_millis_earliest_start_time: int | None
    priority: int
    labels: list[str]
    requester: str | None


class Ranked(BaseModel):
    robot: str
    distance: float
    coverage: float


class TaskOut(BaseModel):
    booking: Booking
    query: dict
    policy: str
    status: TaskStatus
    assigned_to: list[str]
    coverage: float | None
    missing: list[str]
    ranking: list[Ranked]
    unix_millis_start_time: int | None
    unix_millis_finish_time: int | None
    reason: str


class EventOut(BaseModel):
    seq: int
    type: str
    unix_millis_time: int
    robot: str | None
    task: str | None
    reason: str
    data: dict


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


class RankedRobot(BaseModel):
    robot: str
    distance: float
    coverage: float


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
