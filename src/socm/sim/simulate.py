"""Missions over time: a discrete-event simulator that drives the fleet core.

Robots start at their places and travel at a speed (or by a travel-time
matrix). Tasks arrive, wait for their predecessors, and are decided by a
planner (:mod:`socm.planners`, the same the live fleet runs); their robots
travel to them; a task starts when its last member has arrived and ends
``duration`` later, when its members are free again at its place. Every
change of a robot or a task goes through one :class:`~socm.fleet.Fleet`: the
simulator adds time, travel and batteries, the planner the decisions, and the
state machine is the service's own.

The planner is asked whenever something has changed (a task arrived or was
released, a robot freed, failed or charged), once everything of that instant
has happened; it may also send an idle robot ahead to a place, as a planner
that knows its next stop does.
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..core.allocation import Allocator
from ..core.errors import InputError
from ..fleet.dispatch import classes
from ..planners import PLANNERS, PlanContext, make_planner
from .engine import Engine
from .mission import Battery, Mission, SimRobot, SimTask
from .view import EngineView, carry_out

__all__ = ["Battery", "Mission", "Result", "SimRobot", "SimTask", "mission_model",
           "require_static", "simulate"]


@dataclass
class Result:
    """A run's figures (``to_dict`` is the ``--json`` answer)."""

    allocator: str
    makespan: float
    completed: int
    failed: int
    wait_mean: float
    wait_p95: float
    travel: float
    utilisation: float
    compute_seconds: float
    decisions: int
    reassign_seconds: list[float] = field(default_factory=list)  # failure -> new robots
    lost: int = 0                        # tasks a failure left that nobody finished
    down: list[str] = field(default_factory=list)  # the robots that failed
    status: str | None = None            # the MILP's: optimal, feasible, none
    schedule: list[dict] = field(default_factory=list)  # per task: robots, start, end
    charges: int | None = None           # times robots charged (with a battery)

    def to_dict(self) -> dict:
        out = {k: getattr(self, k) for k in (
            "allocator", "makespan", "completed", "failed", "wait_mean", "wait_p95",
            "travel", "utilisation", "compute_seconds", "decisions")}
        out["compute_per_decision"] = self.compute_seconds / max(1, self.decisions)
        out["failures"] = {"robots": self.down, "reassign_seconds": self.reassign_seconds,
                           "lost": self.lost}
        for key in ("status", "charges"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        return out


def require_static(mission: Mission, loc: tuple = ("planner",)) -> None:
    """The mission of a planner of static instances (``milp``): an MRTA instance, every
    task there at 0."""
    if mission.instance is None or any(t.arrival > 0 for t in mission.tasks):
        raise InputError("the milp planner solves static instances (an MRTA file, every "
                         "task there at time 0)", loc, code="invalid_choice")


def simulate(mission: Mission, planner: str = "socm", *, model: Allocator | None = None,
             seed: int = 0, time_limit: float = 60.0,
             progress: Callable[[int, int], None] | None = None) -> Result:
    """Run ``mission`` with ``planner`` (one of :data:`~socm.planners.PLANNERS`) until
    every task it can is done; ``progress(done, total)`` is told of each task done."""
    if planner not in PLANNERS:
        raise InputError(f"unknown planner {planner!r}: one of {', '.join(PLANNERS)}",
                         ("planner",), code="invalid_choice")
    if not PLANNERS[planner].live:
        require_static(mission)
    model = model if model is not None else mission_model(mission, seed)
    engine = Engine(mission, model)
    view = EngineView(engine)
    started = time.perf_counter()
    decider = make_planner(planner, PlanContext(mission.instance, time_limit))
    compute = time.perf_counter() - started  # a planner's planning counts
    for task in mission.tasks:
        engine.push(task.arrival, "arrive_task", task.id)
    for at, name in mission.failures:
        engine.push(at, "fail", name)
    decisions, total = 0, len(mission.tasks)
    while engine.queue and len(engine.done) < total:
        at, _, _, kind, data = heapq.heappop(engine.queue)
        engine.now = at
        if kind == "arrive_task":
            task = engine.spec[data]
            # (a task may have been released already, by its last predecessor ending now)
            if task.id not in engine.released and all(a in engine.done for a in task.after):
                engine.release(task)
        elif kind == "arrive":
            engine.on_arrive(*data)
        elif kind == "fail":
            engine.on_fail(data)
        elif kind == "charged":
            engine.on_charged(data)
        elif kind == "finish":
            for follower in engine.on_finish(*data):
                if follower.id not in engine.released and \
                        follower.arrival <= engine.now and \
                        all(a in engine.done for a in follower.after):
                    engine.release(follower)
            if progress is not None:
                progress(len(engine.done), total)
        if not engine.changed or (engine.queue and engine.queue[0][0] == at):
            continue  # decide once everything of this instant has happened
        engine.changed = False
        started = time.perf_counter()
        decisions += carry_out(engine, decider.plan(view))
        compute += time.perf_counter() - started
        engine.freed.clear()
        engine.entered.clear()
    return _result(mission, engine, planner, compute, decisions,
                   getattr(decider, "status", None))


def _result(mission, engine, allocator, compute, decisions, status) -> Result:
    waits = [engine.started[t] - engine.spec[t].arrival for t in engine.started]
    ends = list(engine.done.values())

    def home(name: str) -> float:
        i = engine.index[name]
        return mission.travel_time(engine.place[i], mission.end)

    # a robot still going at the end, or one that failed only after it was back
    working = [n for n in engine.names if n not in engine.down or (
        mission.end is not None
        and engine.down[n] >= engine.ready[engine.index[n]] + home(n))]
    if mission.end is not None:  # the robots still going return to the end depot
        makespan = max((engine.ready[engine.index[n]] + home(n) for n in working),
                       default=max(ends, default=0.0))
        engine.distance += sum(home(n) for n in working) * mission.speed
    else:
        makespan = max(ends, default=0.0)
    schedule = [{"task": t, "robots": engine.team[t], "start": engine.started[t],
                 "end": engine.done[t]} for t in sorted(engine.done, key=engine.started.get)]
    failed = len(mission.tasks) - len(engine.done)
    span = makespan * len(mission.robots)
    return Result(allocator, float(makespan), len(engine.done), failed,
                  float(np.mean(waits)) if waits else 0.0,
                  float(np.percentile(waits, 95)) if waits else 0.0,
                  float(engine.distance), float(engine.busy / span) if span else 0.0,
                  compute, decisions, engine.reassign,
                  sum(t not in engine.done for t in engine.hit),
                  [n for n in engine.names if n in engine.down], status, schedule,
                  engine.charges if mission.battery is not None else None)


def mission_model(mission: Mission, seed: int = 0) -> Allocator:
    """The map the planners rank with: trained on the mission's kinds of
    task (each distinct requirement set once) and its robots."""
    from ..core.model import SOCM
    from ..core.scenario import Scenario

    _, kinds = classes(t.requires for t in mission.tasks)
    scenario = Scenario.model_validate({
        "name": "mission",
        "features": [{"name": f, "group": "descriptor"} for f in mission.features],
        "tasks": [{"id": f"kind_{i}", "requires": k} for i, k in enumerate(kinds)],
        "robots": [{"name": r.name, "capabilities": r.capabilities} for r in mission.robots]})
    return SOCM(random_state=seed).fit(scenario)
