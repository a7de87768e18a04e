"""Missions of the benchmark's kind over time, and the replay of a static schedule
(robots' routes) to the times it implies."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..io.generate import generate_instance
from ..io.mrta import MRTAInstance
from .mission import Mission, SimTask

__all__ = ["Replay", "generate_mission", "replay_routes"]


@dataclass(frozen=True)
class Replay:
    """What routes lead to: each task's start, each robot's return to the end depot,
    and the makespan (the last return)."""

    starts: dict[int, float]
    returns: tuple[float, ...]
    makespan: float


def replay_routes(instance: MRTAInstance, routes: list[list[int]]) -> Replay:
    """Run robots along ``routes`` (the tasks each visits, in order) as early as they
    can: a task starts when its last member has arrived and its predecessors have
    finished; its members leave together when it ends. Refuses routes that miss a
    task, or wait on each other in a circle."""
    n, T_e, T_t = instance.n_tasks, instance.T_e, instance.T_t
    if len(routes) != instance.n_robots:
        raise InputError(f"{len(routes)} routes for {instance.n_robots} robots",
                         code="invalid_input")
    members: dict[int, list[int]] = {t: [] for t in range(1, n + 1)}
    for k, route in enumerate(routes):
        if not isinstance(route, list | tuple):
            raise InputError(f"robot {k}'s route is a list of tasks", ("routes", k),
                             code="wrong_type")
        for t in route:
            if isinstance(t, bool) or not isinstance(t, int | np.integer):
                raise InputError(f"robot {k}'s route holds {t!r}: tasks are numbers",
                                 ("routes", k), code="wrong_type")
            if t not in members or k in members[t]:
                raise InputError(f"robot {k}'s route visits {t!r}: tasks are 1 to {n}, "
                                 "each once", ("routes", k), code="invalid_input")
            members[t].append(k)
    unvisited = [t for t, team in members.items() if not team]
    if unvisited:
        raise InputError(f"no robot visits task {unvisited[0]}", ("routes",),
                         code="invalid_input")
    for t, team in members.items():
        if not (instance.Q[team].any(axis=0) >= instance.R[t]).all():
            raise InputError(f"the robots visiting task {t} lack a skill it requires",
                             ("routes",), code="invalid_input")
    before: dict[int, list[int]] = {t: [] for t in members}
    for a, b in instance.precedence:
        before[b].append(a)
    at = [0] * len(routes)          # each robot's next stop on its route
    free = [0.0] * len(routes)      # when each robot left its last place
    where = [0] * len(routes)       # its last place (0: the start depot)
    starts: dict[int, float] = {}
    while len(starts) < n:
        progressed = False
        for t, team in members.items():
            ready = (t not in starts and all(routes[k][at[k]] == t for k in team
                                             if at[k] < len(routes[k]))
                     and all(at[k] < len(routes[k]) for k in team)
                     and all(a in starts for a in before[t]))
            if not ready:
                continue
            arrive = max(free[k] + T_t[where[k], t] for k in team)
            start = max([arrive] + [starts[a] + T_e[a] for a in before[t]])
            starts[t] = float(start)
            for k in team:
                at[k] += 1
                free[k], where[k] = start + T_e[t], t
            progressed = True
        if not progressed:
            raise InputError("the routes wait on each other in a circle (or on a task a "
                             "precedence pair holds back)", ("routes",), code="invalid_input")
    end = n + 1
    returns = tuple(float(free[k] + T_t[where[k], end]) for k in range(len(routes)))
    return Replay(starts, returns, max(returns))


def generate_mission(n_tasks: int, n_robots: int, n_skills: int, *, rate: float | None = None,
                     kinds: int = 20, seed: int = 0, speed: float = 1.0) -> Mission:
    """A mission over time, of the benchmark's kind: robots with binary skills at a
    depot (the middle of a 100 x 100 grid); tasks of ``kinds`` kinds (requirement
    sets, every skill held by some robot), durations uniform in [50, 100), at
    uniform places on the grid, arriving as a Poisson stream of ``rate`` a second
    (all at once when ``None``); travel is distance over ``speed``."""
    base = Mission.from_instance(generate_instance(kinds, n_robots, n_skills, seed=seed))
    rng = np.random.default_rng([seed, 1])
    kind = rng.integers(0, kinds, n_tasks)
    gaps = (np.zeros(n_tasks) if rate is None
            else rng.exponential(1.0 / rate, n_tasks))
    arrivals = np.cumsum(gaps)
    coords = np.vstack([[50.0, 50.0], rng.uniform(0, 100, (n_tasks, 2))])
    durations = rng.integers(50, 100, n_tasks).astype(float)
    tasks = tuple(SimTask(f"task_{i + 1}", i + 1, float(durations[i]),
                          base.tasks[kind[i]].requires, float(arrivals[i]))
                  for i in range(n_tasks))
    return Mission(base.robots, tasks, base.features, coords=coords, speed=speed)
