"""The allocators of the mission simulator, behind one interface.

``ALLOCATORS[name](mission, engine, time_limit)`` prepares (a planner plans
here) and returns ``decide(engine) -> int``, which the simulator calls whenever
something has changed; it sends tasks with ``engine.assign`` (and may send idle
robots ahead with ``engine.move``) and returns how many it sent.

- ``socm``: the map's ranking, coverage first, then travel time, with coalitions,
  holding a task for busy robots that will be there sooner;
- ``greedy``: the task the smallest coalition of free robots covers, soonest first;
- ``ssi``: a sequential single-item auction over plans;
- ``cbba``: the consensus-based bundle algorithm over plans;
- ``milp``: the exact static optimum, followed stop by stop.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..core.errors import InputError
from ..core.teams import smallest_team

if TYPE_CHECKING:
    from .engine import Engine, Mission, SimTask

__all__ = ["ALLOCATORS", "minimal_teams", "require_static"]

#: Search steps spent listing one kind of task's minimal teams of robot types.
MAX_TEAM_STEPS = 100_000


def minimal_teams(need: dict[str, float], types: list[dict[str, float]]
                  ) -> list[tuple[int, ...]]:
    """Every set of robot types that together covers ``need`` with no member to
    spare (each has a requirement no other member has), smallest first.

    A smallest team of robots never holds two of one type (one would be spare),
    so the online allocators choose among these, each type standing for its
    best-placed free robot. The search branches on the first requirement not yet
    covered; past :data:`MAX_TEAM_STEPS` steps it stops with the teams it has.
    """
    gives = [frozenset(f for f, w in need.items() if caps.get(f, 0.0) >= w)
             for caps in types]
    wanted = frozenset(need)
    found: set[tuple[int, ...]] = set()
    steps = 0

    def grow(team: tuple[int, ...], covered: frozenset) -> None:
        nonlocal steps
        steps += 1
        if steps > MAX_TEAM_STEPS:
            return
        missing = [f for f in need if f not in covered]
        if not missing:
            spare = any(wanted <= frozenset().union(*(gives[o] for o in team if o != m))
                        for m in team)
            if not spare:
                found.add(tuple(sorted(team)))
            return
        for t, gift in enumerate(gives):
            if missing[0] in gift and t not in team:
                grow(team + (t,), covered | gift)

    grow((), frozenset())
    return sorted(found, key=lambda team: (len(team), team))


class _Kind:
    """One kind of task's minimal teams, as a (teams, types) mask, their sizes, and
    for ``socm`` each team's standing by its members' coverage (0 the best)."""

    def __init__(self, teams: list[tuple[int, ...]], n_types: int, coverage: np.ndarray):
        self.teams = teams
        self.mask = np.zeros((len(teams), n_types), bool)
        for j, team in enumerate(teams):
            self.mask[j, list(team)] = True
        self.size = self.mask.sum(axis=1)
        profiles = [tuple(sorted(-coverage[t] for t in team)) for team in teams]
        ranks = {p: r for r, p in enumerate(sorted(set(profiles)))}
        self.standing = np.array([ranks[p] for p in profiles], dtype=np.intp)
        self.usable: dict[bytes, np.ndarray] = {}  # free types -> the teams to choose from


def _online(by_coverage: bool, ahead: bool = False):
    """The online allocators (``socm`` with ``by_coverage``, ``greedy`` without).

    While some waiting task has a team of free robots: for each task the smallest
    team (``socm``: of those, the one whose members the map ranks highest by
    coverage), the one whose last member is there soonest; then ``socm`` sends
    the task that can start soonest, ``greedy`` the one with the smallest team
    (then the soonest), ties the oldest first. Everything is by kind of task and
    type of robot, so a decision costs the free robots times the waiting tasks in
    a few array operations, not a team search per task.

    With ``ahead``, robots holding a task count too, from where and when it is
    expected to end: a task whose soonest team has busy members is held for them
    (each robot is held for one task at most), its free members go ahead and
    wait there, and it is sent when they are all free.
    """
    kinds: dict[int, _Kind] = {}
    held: dict[str, list[int]] = {}  # fleet task -> its team, while some are busy
    holder: dict[int, str] = {}      # robot -> the task held for it

    def kind_table(engine: Engine, kind: int) -> _Kind:
        if kind not in kinds:
            need = engine.kinds[kind]
            coverage = np.zeros(len(engine.types))
            if by_coverage:  # the map's coverage of the kind, per type of robot
                _, first = np.unique(engine.type_of, return_index=True)  # one robot a type
                ranking = engine.fleet.live_model().allocate({"requires": need}).ranking
                by_robot = {r["robot"]: r["coverage"] for r in ranking}
                coverage = np.array([by_robot[engine.names[i]] for i in first])
            kinds[kind] = _Kind(minimal_teams(need, engine.types), len(engine.types), coverage)
        return kinds[kind]

    def best_of_kind(engine: Engine, kind: int, table: _Kind, pool: np.ndarray,
                     has: np.ndarray):
        usable = table.usable.get(has.tobytes())
        if usable is None:
            ok = ~(table.mask & ~has[None, :]).any(axis=1)
            usable = np.flatnonzero(ok)
            if len(usable):
                usable = usable[table.size[usable] == table.size[usable].min()]
                if by_coverage:
                    usable = usable[table.standing[usable] == table.standing[usable].min()]
            table.usable[has.tobytes()] = usable
        if not len(usable):
            return None
        ids = list(engine.waiting[kind])
        places = np.array([engine.by_fleet[f].place for f in ids], dtype=np.intp)
        involved = np.flatnonzero(table.mask[usable].any(axis=0))
        soonest = np.full((len(engine.types), len(ids)), np.inf)
        nearest = np.zeros((len(engine.types), len(ids)), dtype=np.intp)
        for t in involved:
            robots = pool[engine.type_of[pool] == t]
            times = engine.etas(robots, places, after_task=ahead)
            pick = times.argmin(axis=0)
            nearest[t] = robots[pick]
            soonest[t] = times[pick, np.arange(len(ids))]
        start = np.where(table.mask[usable][:, :, None], soonest[None], -np.inf).max(axis=1)
        team = start.argmin(axis=0)  # per task, among its usable teams
        when = start[team, np.arange(len(ids))]
        numbers = np.array([engine.fleet.tasks[f].number for f in ids])
        j = np.lexsort((numbers, when))[0]
        size = int(table.size[usable[0]])
        key = (float(when[j]), size) if by_coverage else (size, float(when[j]))
        members = [int(nearest[t, j]) for t in table.teams[usable[team[j]]]]
        return (*key, int(numbers[j])), ids[j], members

    def send(engine: Engine, task: str, members: list[int]) -> None:
        spec = engine.by_fleet[task]
        order = sorted(members, key=lambda i: (engine.eta(engine.names[i], spec.place), i))
        engine.assign(task, [engine.names[i] for i in order])

    def go_ahead(engine: Engine, task: str, members: list[int]) -> None:
        spec = engine.by_fleet[task]
        for i in members:
            if engine.free[i] and engine.place[i] != spec.place:
                engine.set_out(engine.names[i], spec)

    def hold(engine: Engine, task: str, members: list[int]) -> None:
        del engine.waiting_of(task)[task]
        held[task] = members
        holder.update(dict.fromkeys(members, task))
        go_ahead(engine, task, members)

    def unhold(engine: Engine, task: str) -> list[int]:
        members = held.pop(task)
        for i in members:
            del holder[i]
        return members

    def decide(engine: Engine) -> int:
        made = 0
        for i in engine.freed:  # free or failed since the last decision
            task = holder.get(i)
            if task is None:
                continue
            if not engine.alive[held[task]].all():  # a member failed: decided anew
                unhold(engine, task)
                engine.waiting_of(task)[task] = None
            elif engine.free[held[task]].all():
                send(engine, task, unhold(engine, task))
                made += 1
            else:
                go_ahead(engine, task, [i])
        taken = np.zeros(len(engine.names), bool)
        taken[list(holder)] = True
        while True:
            pool = np.flatnonzero((engine.alive if ahead else engine.free) & ~taken)
            if not len(pool):
                return made
            has = np.zeros(len(engine.types), bool)
            has[engine.type_of[pool]] = True
            best = None
            for kind, waiting in enumerate(engine.waiting):
                if waiting:
                    found = best_of_kind(engine, kind, kind_table(engine, kind), pool, has)
                    if found is not None and (best is None or found[0] < best[0]):
                        best = found
            if best is None:
                return made
            _, task, members = best
            if engine.free[members].all():
                send(engine, task, members)
                made += 1
            else:
                hold(engine, task, members)
                taken[members] = True
    return decide


def _socm(mission: Mission, engine: Engine, time_limit: float):
    """:func:`_online` by the map's coverage, holding tasks for busy robots."""
    return _online(by_coverage=True, ahead=True)


def _greedy(mission: Mission, engine: Engine, time_limit: float):
    """:func:`_online` over free robots only, the smallest team first."""
    return _online(by_coverage=False)


def _capable(engine: Engine, task: SimTask, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    features = list(task.requires)
    need = np.array([task.requires[f] for f in features])
    caps = np.array([[engine.fleet.robots[n].capabilities.get(f, 0.0) for f in features]
                     for n in names]).reshape(len(names), len(features))
    return need, caps >= need[None, :]


def _follow_plans(engine: Engine, plans: dict[str, list[str]]) -> int:
    """Carry out per-robot plans (task ids in order): a free robot goes ahead to its
    next stop; a task is sent when it is the next stop of every robot planned for it
    and all of them are free (the early ones waiting there)."""
    made = 0
    free = set(engine.free_robots())
    for name in sorted(free):
        if plans[name] and engine.place_of(name) != engine.spec[plans[name][0]].place:
            engine.set_out(name, engine.spec[plans[name][0]])
    for task in engine.fleet.queue():
        spec = engine.by_fleet[task.id]
        team = [n for n, stops in plans.items() if spec.id in stops]
        if team and all(n in free and plans[n][0] == spec.id for n in team):
            engine.assign(task.id, team)
            for n in team:
                plans[n].pop(0)
            free -= set(team)
            made += 1
    return made


def _soonest_team(need: np.ndarray, capable: np.ndarray, order: list[str]) -> list[str] | None:
    """The team that could start soonest: robots in ``order`` of when they
    could be there; the shortest prefix of it holding a covering team holds the one
    whose last member comes first (the smallest such team, best-placed first)."""
    covered = np.zeros(len(need), bool)
    for m in range(len(order)):
        covered |= capable[m]
        if covered.all():
            team = smallest_team(need, capable[:m + 1], list(range(m + 1)), max_size=m + 1)
            if team.complete:
                return [order[i] for i in team.members]
    return None


def _plan_end(engine: Engine, name: str, stops: list[str]) -> tuple[int, float]:
    """Where and when a robot would end ``stops`` on its own (waits not counted)."""
    i = engine.index[name]
    place, at = int(engine.place[i]), max(engine.now, engine.ready[i])
    for task_id in stops:
        spec = engine.spec[task_id]
        at += engine.mission.travel_time(place, spec.place) + spec.duration
        place = spec.place
    return place, at


def _plan_tail(engine: Engine, name: str, plans: dict[str, list[str]],
               until: dict[str, tuple[int, float]], free: set[str]) -> tuple[int, float]:
    """Where and when a robot could take a new task: after its plan (``until``, waits
    counted), or where it is once there when it has none and is free."""
    i = engine.index[name]
    here = (int(engine.place[i]), max(engine.now, engine.ready[i]))
    if plans[name] or name not in free:
        if name in until:
            return until[name]
        return _plan_end(engine, name, plans[name]) if plans[name] else here
    return here


def require_static(mission: Mission, loc: tuple = ("allocator",)) -> None:
    """The ``milp`` allocator's mission: an MRTA instance, every task there at 0."""
    if mission.instance is None or any(t.arrival > 0 for t in mission.tasks):
        raise InputError("the milp allocator solves static instances (an MRTA file, every "
                         "task there at time 0)", loc, code="invalid_choice")


def _milp(mission: Mission, engine: Engine, time_limit: float):
    """The static optimum (:func:`~socm.research.milp.solve_milp`), followed stop by
    stop (:func:`_follow_plans`); after a failure the tasks it leaves without a plan
    are auctioned as ``ssi`` does (the optimum was for the fleet as it was)."""
    from .milp import solve_milp

    require_static(mission)
    best = solve_milp(mission.instance, time_limit=time_limit)
    plans = {r.name: [f"task_{t}" for t in route]
             for r, route in zip(mission.robots, best.routes or [[]] * len(mission.robots),
                                 strict=True)}
    decide = _planner(mission, _auction, plans)
    decide.status = best.status
    return decide


def _ssi(mission: Mission, engine: Engine, time_limit: float):
    """A sequential single-item auction (:func:`_auction`) over plans carried out stop
    by stop (:func:`_follow_plans`)."""
    return _planner(mission, _auction)


def _planner(mission: Mission, plan, plans: dict[str, list[str]] | None = None):
    """The decisions of a planner: a failed robot's tasks leave the plans
    (:func:`_drop_failed`), ``plan(mission, engine, plans, until, waiting)`` adds the
    waiting tasks no plan holds to the robots' plans (``until``: where and when each
    plan ends), which are then carried out stop by stop (:func:`_follow_plans`)."""
    plans = plans if plans is not None else {r.name: [] for r in mission.robots}
    until: dict[str, tuple[int, float]] = {}

    def decide(engine: Engine) -> int:
        _drop_failed(engine, plans, until)
        waiting = _unplanned(engine, plans)
        if waiting:
            plan(mission, engine, plans, until, waiting)
        return _follow_plans(engine, plans)
    return decide


def _cbba(mission: Mission, engine: Engine, time_limit: float):
    """The consensus-based bundle algorithm (:func:`~socm.research.cbba.cbba`) over
    plans carried out stop by stop (:func:`_follow_plans`).

    Coalitions: a task is cut into roles, one per requirement, and a robot may win
    the roles its capabilities fill (the capability mask), several of one task
    too; the task's team is its roles' winners, less any member the others make
    spare. CBBA does not make a team start together: each winner plans its own
    arrival, the task starts when the last is there, and the tasks won in one
    auction join every member's plan in one order (their planned start), so robots
    never wait on each other in a circle. A task some role of which no robot won
    waits for the next auction; after a failure the failed robot's tasks are
    auctioned again.
    """
    return _planner(mission, _bundles)


def _bundles(mission: Mission, engine: Engine, plans: dict[str, list[str]],
             until: dict[str, tuple[int, float]], waiting: list[SimTask]) -> None:
    """One CBBA auction of the ``waiting`` tasks' roles, among the robots still going."""
    from .cbba import cbba

    agents = list(plans)
    free = set(engine.free_robots())
    ends = [_plan_tail(engine, n, plans, until, free) for n in agents]
    roles = [(k, f) for k, spec in enumerate(waiting) for f in spec.requires]
    capable = np.array([[engine.fleet.robots[n].capabilities.get(f, 0.0)
                         >= waiting[k].requires[f] for k, f in roles] for n in agents], bool)
    places = np.unique([*(p for p, _ in ends), *(spec.place for spec in waiting)])
    local = {int(p): i for i, p in enumerate(places)}
    won = cbba(capable.reshape(len(agents), len(roles)),
               [local[waiting[k].place] for k, _ in roles],
               [waiting[k].duration for k, _ in roles], [k for k, _ in roles],
               [local[p] for p, _ in ends], [t for _, t in ends],
               engine.mission.travel_times(places, places))
    arrive = {(i, item): at for i, (path, times) in enumerate(zip(won.paths, won.arrivals,
                                                                 strict=True))
              for item, at in zip(path, times, strict=True)}
    items_of: dict[int, list[int]] = {}
    for j, (k, _) in enumerate(roles):
        items_of.setdefault(k, []).append(j)
    planned = []
    for k, spec in enumerate(waiting):
        items = items_of[k]
        if any(won.winners[j] < 0 for j in items):
            continue  # a role nobody can fill now: the next auction
        team = {int(won.winners[j]): arrive[int(won.winners[j]), j] for j in items}
        team = _without_spares(engine, spec, team, agents)
        planned.append((max(team.values()), spec.id, [agents[i] for i in team]))
    for start, task_id, team in sorted(planned):
        for name in team:  # it ends where and when the task does, waits counted
            plans[name].append(task_id)
            until[name] = (engine.spec[task_id].place, start + engine.spec[task_id].duration)


def _without_spares(engine: Engine, spec: SimTask, team: dict[int, float],
                    agents: list[str]) -> dict[int, float]:
    """Drop members the others make spare, the latest to arrive first."""
    for i in sorted(team, key=lambda i: (-team[i], i)):
        rest = [agents[o] for o in team if o != i]
        if rest and _capable(engine, spec, rest)[1].any(axis=0).all():
            del team[i]
    return team


def _drop_failed(engine: Engine, plans: dict[str, list[str]],
                 until: dict[str, tuple[int, float]]) -> None:
    """A failed robot's tasks leave every plan, to be won again."""
    for name in set(engine.down) & set(plans):
        for task_id in plans.pop(name):
            for other in plans:
                if task_id in plans[other]:
                    plans[other].remove(task_id)
                    until[other] = _plan_end(engine, other, plans[other])
        until.pop(name, None)


def _unplanned(engine: Engine, plans: dict[str, list[str]]) -> list[SimTask]:
    """Waiting and in no plan: new, or back from a failure (the one it was doing too)."""
    planned = {task_id for stops in plans.values() for task_id in stops}
    return [spec for spec in (engine.by_fleet[t.id] for t in engine.fleet.queue())
            if spec.id not in planned]


def _auction(mission: Mission, engine: Engine, plans: dict[str, list[str]],
             until: dict[str, tuple[int, float]], waiting: list[SimTask]) -> None:
    """The ``waiting`` tasks are auctioned one at a time: for each, the
    robots that together cover it at the least cost bid (a robot's cost: the time it
    could be there, after what it already won, travel included); the task whose team
    would finish it soonest is won and appended to its members' plans, and the
    auction goes on."""
    free = set(engine.free_robots())
    ends = {n: _plan_tail(engine, n, plans, until, free) for n in plans}
    while waiting:
        best = None
        for spec in waiting:
            eta = {n: at + mission.travel_time(place, spec.place)
                   for n, (place, at) in ends.items()}
            order = sorted(plans, key=lambda n, e=eta: (e[n], n))
            need, capable = _capable(engine, spec, order)
            robots = _soonest_team(need, capable, order)
            if robots is None:
                continue
            start = max(eta[n] for n in robots)
            key = (start + spec.duration, len(robots), spec.id)
            if best is None or key < best[0]:
                best = (key, spec, robots, start)
        if best is None:
            return
        _, spec, robots, start = best
        for n in robots:  # only the winners' plans end elsewhere now
            plans[n].append(spec.id)
            until[n] = ends[n] = (spec.place, start + spec.duration)
        waiting.remove(spec)


ALLOCATORS = {"socm": _socm, "greedy": _greedy, "ssi": _ssi, "cbba": _cbba, "milp": _milp}
