"""The planners' simulator adapter: the simulator's state as a planner sees it
(:class:`EngineView`, a :class:`~socm.planners.base.FleetView` over the engine's
own arrays, nothing copied), and a plan carried out in simulated time
(:func:`carry_out`): a team set out for its task, a robot sent ahead."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import cached_property

import numpy as np

from ..core.allocation import Allocation
from ..core.query import Query
from ..planners import Assign, GoAhead, Plan, Refuse, TaskView
from .engine import Engine

__all__ = ["EngineView", "carry_out"]


class EngineView:
    """The :class:`~socm.sim.engine.Engine` as a :class:`~socm.planners.base.FleetView`.
    Robots never change during a run, so ``generation`` stays 0, and only the planner
    takes tasks out of the queue, so ``left`` stays empty."""

    generation = 0
    left: Sequence[str] = ()  # only the planner takes tasks out of the queue here

    def __init__(self, engine: Engine):
        self._engine = engine
        self.names: Sequence[str] = engine.names
        self.index: Mapping[str, int] = engine.index
        self.types: Sequence[Mapping[str, float]] = engine.types
        self.type_of = engine.type_of
        self.feature_names: Sequence[str] = engine.fleet.feature_names
        self.free, self.alive = engine.free, engine.alive
        self.place, self.ready = engine.place, engine.ready
        self.next_place, self.next_free = engine.next_place, engine.next_free
        self.freed: Sequence[int] = engine.freed
        self.entered: Sequence[str] = engine.entered

    @property
    def now(self) -> float:
        return self._engine.now

    @property
    def queue(self) -> list[TaskView]:
        views = self._engine.views
        return [views[t.id] for t in self._engine.fleet.queue()]

    def task(self, task_id: str) -> TaskView:
        return self._engine.views[task_id]

    def queued(self, task_id: str) -> bool:
        task = self._engine.fleet.tasks.get(task_id)
        return task is not None and task.status == "queued"

    def place_of(self, task_id: str) -> int:
        return self._engine.spec[task_id].place

    def capabilities(self, name: str) -> Mapping[str, float]:
        return self._engine.fleet.robots[name].capabilities

    def travel_times(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return self._engine.mission.travel_times(a, b)

    def travel_time(self, a: int, b: int) -> float:
        return self._engine.mission.travel_time(a, b)

    def arrival(self, robot: int, task: TaskView) -> float:
        return self._engine.arrival(robot, task)

    def allocation(self, query: Query) -> Allocation:
        return self._engine.fleet.allocation(query)

    def able(self, task: TaskView) -> np.ndarray:
        return self._everyone  # a mission's robots may do any of its tasks

    @cached_property
    def _everyone(self) -> np.ndarray:
        return np.ones(len(self.names), bool)


def carry_out(engine: Engine, plan: Plan) -> int:
    """Carry out ``plan``'s actions in order; how many tasks were sent."""
    sent = 0
    for action in plan.actions:
        if isinstance(action, Assign):
            engine.assign(action.task, list(action.robots))
            sent += 1
        elif isinstance(action, GoAhead):
            engine.set_out(action.robot, engine.spec[action.task])
        elif isinstance(action, Refuse):
            engine.refuse(action.task, list(action.missing), action.reason)
        else:
            raise ValueError(f"not a planner's action: {action!r}")
    return sent
