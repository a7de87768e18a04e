"""The planner seam: what a planner reads (a :class:`FleetView`), what it answers (a
:class:`Plan`), and the :class:`Planner` protocol.

A planner is asked whenever something that can change a decision has happened:
a task arrived or came back to the queue, a robot was freed, failed, charged or
changed, the model changed. It reads the view, never changes it, and answers
with actions in the order it made them; its caller carries them out in that
order: the live fleet as events (:mod:`socm.fleet.dispatch`), the simulator
as robots moving in simulated time (:mod:`socm.sim.engine`). So the same
planner runs a live fleet and a simulated mission, and makes the same
decisions on the same fleet.

Robots are rows of the view's arrays (``index[name]``); places are opaque
integers that only :meth:`FleetView.travel_times` reads (a place without a
known position is 0 s from everywhere).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np

if TYPE_CHECKING:
    from ..core.allocation import Allocation
    from ..core.query import Query
    from ..io.mrta import MRTAInstance

__all__ = ["Action", "Assign", "FleetView", "GoAhead", "Plan", "PlanContext", "Planner",
           "Refuse", "TaskView"]


@dataclass(frozen=True, slots=True)
class Assign:
    """Send ``robots`` (free ones; the first leads) to the queued task ``task`` now."""

    task: str
    robots: tuple[str, ...]


@dataclass(frozen=True, slots=True)
class GoAhead:
    """Send the free ``robot`` ahead to ``task``'s place, to wait there for the rest of
    the team the task is held for."""

    robot: str
    task: str


@dataclass(frozen=True, slots=True)
class Refuse:
    """Fail the queued task ``task`` now: no robot of the fleet can do it."""

    task: str
    missing: tuple[str, ...]
    reason: str


Action = Assign | GoAhead | Refuse


@dataclass
class Plan:
    """A planner's answer: ``actions`` in the order they were decided, and, from a
    planner that plans ahead, each robot's next tasks in order (``schedule``, task
    ids; shown to operators, not carried out)."""

    actions: list[Action] = field(default_factory=list)
    schedule: dict[str, list[str]] | None = None


@dataclass(frozen=True, slots=True)
class TaskView:
    """An open task no robot holds, as a planner sees it.

    ``id`` is the fleet's id (actions name it; the simulator names a mission's
    tasks as the mission does); ``number`` is its arrival order; ``needs`` what a
    robot or team must cover (the requirements, or what a cue most likely needs);
    ``action`` the type of what is done there (VDA 5050's ``actionType``); tasks of
    one ``kind`` have the same needs and action. ``duration`` is an estimate in
    seconds (0 when not given)."""

    id: str
    number: int
    priority: int
    policy: str
    query: Query
    needs: Mapping[str, float]
    kind: int
    place: int
    duration: float
    arrival: float
    action: str = "noop"


class FleetView(Protocol):
    """A read-only view of a fleet at ``now``, the same for the live fleet and the
    simulator.

    Robots (rows): ``names``, ``index``; robots of one type (``type_of``, into
    ``types``: their capabilities) have the same capabilities; ``generation``
    changes whenever robots or their capabilities or the model change (tables a
    planner keeps by type or kind must then be rebuilt). ``free``: can take a
    task now; ``alive``: is going (not offline, in error or silent), so a planner
    may plan for it. ``place`` and ``ready``: where each robot is, or is heading,
    and when it is there; ``next_place`` and ``next_free``: where and when it is
    next free (its task's place and expected end while it holds one). ``freed``:
    rows freed or gone down since the planner last decided, in order;
    ``entered``: tasks that entered the queue since then (new, or back after a
    failure), in order; ``left``: tasks that left it since then by no action of
    the planner's (canceled, failed, or sent by another process's planner).
    """

    @property
    def now(self) -> float: ...
    @property
    def names(self) -> Sequence[str]: ...
    @property
    def index(self) -> Mapping[str, int]: ...
    @property
    def types(self) -> Sequence[Mapping[str, float]]: ...
    @property
    def type_of(self) -> np.ndarray: ...
    @property
    def generation(self) -> int: ...
    @property
    def feature_names(self) -> Sequence[str]: ...
    @property
    def free(self) -> np.ndarray: ...
    @property
    def alive(self) -> np.ndarray: ...
    @property
    def place(self) -> np.ndarray: ...
    @property
    def ready(self) -> np.ndarray: ...
    @property
    def next_place(self) -> np.ndarray: ...
    @property
    def next_free(self) -> np.ndarray: ...
    @property
    def freed(self) -> Sequence[int]: ...
    @property
    def entered(self) -> Sequence[str]: ...
    @property
    def left(self) -> Sequence[str]: ...

    @property
    def queue(self) -> Sequence[TaskView]:
        """The tasks waiting for a decision, in the order they are served (priority,
        then age), those that may start now only."""

    def task(self, task_id: str) -> TaskView:
        """A queued task by its fleet id."""

    def queued(self, task_id: str) -> bool:
        """Is ``task_id`` still waiting for a decision?"""

    def place_of(self, task_id: str) -> int:
        """The place of an open task (queued, or held by robots); the simulator knows
        every task of its mission."""

    def capabilities(self, name: str) -> Mapping[str, float]: ...

    def travel_times(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Seconds from each place of ``a`` (rows) to each of ``b`` (columns)."""

    def travel_time(self, a: int, b: int) -> float: ...

    def arrival(self, robot: int, task: TaskView) -> float:
        """When ``robot`` would be at ``task``'s place if sent now, by the caller's own
        rule (the simulator's includes a detour to charge where its battery rule
        asks for one)."""

    def allocation(self, query: Query) -> Allocation:
        """The map's answer to ``query`` over the fleet's robots (ranking, coverage)."""

    def able(self, task: TaskView) -> np.ndarray:
        """Which robots (rows) may do ``task`` at all, whatever they cover: a robot that
        says which actions it can do (a VDA 5050 factsheet) only tasks of those. Robots
        of one type are alike in this too."""


@dataclass(frozen=True)
class PlanContext:
    """What a planner may be given when it is made: a static instance to solve
    (``instance``, for planners that need one) and a time limit for planning."""

    instance: MRTAInstance | None = None
    time_limit: float = 60.0


class Planner(Protocol):
    """Decides which robots do which tasks: ``plan(view)`` whenever something that can
    change a decision has happened. ``live``: whether it can run a live fleet (a
    planner of static instances cannot). A planner may keep state between calls
    (its plans, the tasks it holds): it is made for one fleet or one run."""

    name: ClassVar[str]
    live: ClassVar[bool]

    def __init__(self, context: PlanContext | None = None) -> None: ...

    def plan(self, view: FleetView) -> Plan: ...
