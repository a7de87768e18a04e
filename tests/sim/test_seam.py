"""The planner seam: a mission replayed through the simulator and through the live fleet
core gives the same assignments, for every planner that runs a live fleet.

The live side is the fleet as the service runs it (``Fleet`` with a planner, which
decides on its own after the commands that can change a decision), on a fake
clock, with virtual robots that move and report as the simulator's robots would:
they travel at the mission's speed, report their location when they get
somewhere, start a task when the last member is there, complete it ``duration``
later, and go offline when they fail. The driver knows the simulator's rules,
not its code.
"""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np
import pytest

from socm.fleet import Fleet
from socm.planners import PLANNERS, make_planner
from socm.sim.engine import Engine
from socm.sim.missions import generate_mission
from socm.sim.simulate import mission_model, simulate

LIVE = [name for name, cls in PLANNERS.items() if cls.live]
_RANK = {"finish": 0, "arrive": 1, "ahead": 2, "arrive_task": 3, "fail": 4}


def _sim_assignments(mission, planner, model, monkeypatch):
    """(time, task, robots) of every assignment the simulator makes."""
    made = []
    real = Engine.assign

    def recorded(engine, task_id, robots):
        made.append((engine.now, task_id, tuple(robots)))
        return real(engine, task_id, robots)

    with monkeypatch.context() as patch:
        patch.setattr(Engine, "assign", recorded)
        result = simulate(mission, planner, model=model)
    return made, result


class VirtualFleet:
    """Virtual robots on a live fleet core, and the clock."""

    def __init__(self, mission, planner, model, *, obey_sent: bool = True):
        self.mission, self.obey_sent = mission, obey_sent
        self.fleet = Fleet(model, heartbeat_timeout=math.inf, planner=make_planner(planner),
                           speed=mission.speed)
        self.where = {r.name: r.place for r in mission.robots}  # a robot's place, or goal
        self.ready = dict.fromkeys(self.where, 0.0)            # when it is there
        self.heap: list = []
        self.order = itertools.count()
        self.now = 0.0
        self.made: list[tuple[float, str, tuple[str, ...]]] = []
        self.sent = 0                                         # robots sent ahead
        self.label: dict[str, str] = {}                       # fleet id -> mission id
        self.team: dict[str, list[str]] = {}
        self.here: dict[str, set[str]] = {}
        self.attempt: dict[str, int] = {}
        self.done: set[str] = set()
        for robot in mission.robots:
            self.fleet.register_robot(robot.name, robot.capabilities, 0.0,
                                      location=self._xy(robot.place))

    def _xy(self, place: int) -> dict:
        x, y = self.mission.coords[place]
        return {"x": float(x), "y": float(y)}

    def push(self, at: float, kind: str, data) -> None:
        heapq.heappush(self.heap, (at, _RANK[kind], next(self.order), kind, data))

    def go(self, name: str, place: int) -> float:
        """The robot sets out for ``place`` once where it is going; when it is there."""
        leg = self.mission.travel_time(self.where[name], place)
        self.ready[name] = max(self.now, self.ready[name]) + leg
        self.where[name] = place
        return self.ready[name]

    def react(self, events) -> None:
        for event in events:
            if event.type == "task_dispatched":
                task = event.task
                self.made.append((self.now, self.label[task], tuple(event.data["robots"])))
                self.team[task], self.here[task] = list(event.data["robots"]), set()
                attempt = self.attempt[task] = self.attempt.get(task, 0) + 1
                place = self.spec(task).place
                for name in self.team[task]:
                    self.push(self.go(name, place), "arrive", (task, name, attempt))
            elif event.type == "robot_sent" and self.obey_sent:
                place = self.spec(event.task).place
                at = self.go(event.robot, place)
                self.sent += 1
                self.push(at, "ahead", (event.robot, place, at))

    def spec(self, task_id: str):
        return self.mission.tasks[int(self.label[task_id].removeprefix("task_")) - 1]

    def run(self) -> list[tuple[float, str, tuple[str, ...]]]:
        for task in self.mission.tasks:
            self.push(task.arrival, "arrive_task", task)
        for at, name in self.mission.failures:
            self.push(at, "fail", name)
        fleet = self.fleet
        while self.heap and len(self.done) < len(self.mission.tasks):
            at, _, _, kind, data = heapq.heappop(self.heap)
            self.now = at
            with fleet.deferred():
                if kind == "arrive_task":
                    submitted, events = fleet.submit(
                        {"requires": data.requires}, at, policy="coalition",
                        labels=[data.id], location=self._xy(data.place),
                        duration=data.duration)
                    self.label[submitted.id] = data.id
                elif kind == "ahead":  # there, unless sent elsewhere since
                    name, place, when = data
                    events = []
                    if (self.where[name], self.ready[name]) == (place, when):
                        events = fleet.report(name, at, location=self._xy(place))
                elif kind == "arrive":
                    task, name, attempt = data
                    events = []
                    if attempt == self.attempt[task]:
                        events = fleet.report(name, at, location=self._xy(self.where[name]))
                        self.here[task].add(name)
                        if self.here[task] == set(self.team[task]):
                            events += fleet.start(task, at, by=name)
                            self.push(at + self.spec(task).duration, "finish", (task, attempt))
                elif kind == "finish":
                    task, attempt = data
                    events = []
                    if attempt == self.attempt[task]:
                        events = fleet.complete(task, at)
                        self.done.add(task)
                else:  # fail: it stops for good; its task's pending arrivals no longer count
                    holding = fleet.robots[data].task
                    events = fleet.report(data, at, status="offline")
                    if holding is not None:
                        self.attempt[holding] += 1
            self.react(events)
            if self.heap and self.heap[0][0] == at:
                continue  # decide once everything of this instant has happened
            self.react(fleet.decide(at))
        return self.made


@pytest.fixture(scope="module")
def mission_and_model():
    mission = generate_mission(60, 8, 3, rate=0.08, seed=4).failing(
        [(240.0, "robot_2"), (520.0, "robot_5")])
    return mission, mission_model(mission)


@pytest.mark.parametrize("planner", LIVE)
def test_the_simulator_and_the_live_fleet_make_the_same_assignments(
        planner, mission_and_model, monkeypatch):
    mission, model = mission_and_model
    expected, result = _sim_assignments(mission, planner, model, monkeypatch)
    replay = VirtualFleet(mission, planner, model)
    live = replay.run()
    assert result.completed == len(mission.tasks) and len(expected) >= len(mission.tasks)
    assert [(t, task, team) for t, task, team in live] == \
        [(pytest.approx(t, abs=1e-9), task, team) for t, task, team in expected]
    # these send robots ahead (and the live fleet told its robots to go)
    assert (replay.sent > 0) == (planner in ("socm", "ssi", "cbba"))


def test_the_check_can_fail(mission_and_model, monkeypatch):
    """Live robots that stay put when sent ahead make other assignments: the comparison
    sees the difference."""
    mission, model = mission_and_model
    expected, _ = _sim_assignments(mission, "socm", model, monkeypatch)
    stubborn = VirtualFleet(mission, "socm", model, obey_sent=False).run()
    assert stubborn != expected and len(stubborn) == len(expected)


def test_a_planner_of_static_instances_refuses_a_live_fleet():
    from socm.core.errors import InputError

    with pytest.raises(InputError, match="static instances") as caught:
        make_planner("milp", live=True)
    assert caught.value.code == "invalid_choice"
    assert np.array_equal(sorted(LIVE), sorted(n for n in PLANNERS if n != "milp"))
