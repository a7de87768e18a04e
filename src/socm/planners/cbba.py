"""The consensus-based bundle algorithm (CBBA) of Choi, Brunet & How, "Consensus-Based
Decentralized Auctions for Robust Task Allocation", IEEE T-RO 25(4), 2009, and the
``cbba`` planner built on it (:class:`CbbaPlanner`).

The agents are simulated centrally (rows of arrays), but each uses only its own tables and
what its neighbours send it. A round is:

- Phase 1, bundle construction: an agent adds, one at a time, the item of largest marginal
  score (inserted at the best position of its path) while its bid beats the winning bid
  it knows of.
- Phase 2, consensus: a synchronous exchange in which every agent takes its neighbours'
  winning bids ``y``, winners ``z`` and time stamps ``s`` (the round in which it last had
  news of each agent) and applies the paper's decision rules (its Table I: update, reset
  or leave). Then each agent releases the first item of its bundle it was outbid on and
  every item it added after it (those bids assumed the lost item).

Rounds repeat until nothing changes for as many rounds as the graph's diameter.

Scores are the paper's time-discounted reward: a path scores the sum over its items of
``discount ** ((finish - t0) / time_scale)``, with ``t0`` the earliest agent time (a common
factor: the allocation does not depend on the clock's origin). Ties go to the earlier
insertion position, the lower item index and the lower agent index.
"""

from __future__ import annotations

import operator
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar, Literal

import numpy as np
from numpy.typing import ArrayLike

from ._plans import PlansAhead
from ._teams import capable
from .base import FleetView, TaskView

__all__ = ["CBBAResult", "CbbaPlanner", "cbba"]


@dataclass(frozen=True, eq=False)
class CBBAResult:
    """``paths[i]``: agent i's items in visiting order; ``arrivals[i]``: when it reaches each
    (its start time); ``winners``: each item's agent (-1: nobody); ``bids``: the winning bids
    (0 for no winner); ``rounds``: rounds run; ``converged``: False when ``max_rounds`` ran
    out, in which case remaining conflicts were settled as Phase 2 would (best bid keeps)."""

    paths: list[list[int]]
    arrivals: list[list[float]]
    winners: np.ndarray
    bids: np.ndarray
    rounds: int
    converged: bool


def _array(name: str, x: ArrayLike, shape: tuple[int | None, ...],
           kind: Literal["b", "i", "f"]) -> np.ndarray:
    """``x`` as an array of ``shape`` (None: any length); kind 'b' bool, 'i' int, 'f' float."""
    a = np.asarray(x)
    if a.ndim != len(shape) or any(n not in (None, m) for n, m in zip(shape, a.shape, strict=True)):
        want = tuple("?" if n is None else n for n in shape)
        raise ValueError(f"{name}: shape {a.shape}, expected {want}")
    if kind == "b":
        if a.dtype != bool and not np.isin(a, (0, 1)).all():
            raise ValueError(f"{name}: expected booleans")
        return a.astype(bool)
    if kind == "i":
        if a.dtype.kind not in "iu" and a.size:  # an empty list arrives as float
            raise ValueError(f"{name}: expected integers, got {a.dtype}")
        return a.astype(np.int64)
    if a.dtype.kind not in "iuf" or not np.isfinite(a).all():
        raise ValueError(f"{name}: expected finite numbers")
    return a.astype(np.float64)


def _diameter(adjacent: np.ndarray) -> int:
    """Largest hop count between two agents (a BFS from every agent at once)."""
    reached, hops = np.eye(len(adjacent), dtype=bool), 0
    while not reached.all():
        grown = reached | (reached @ adjacent)
        if (grown == reached).all():
            # agents in different components could never learn of each other's bids
            raise ValueError("neighbours: the communication graph must be connected")
        reached, hops = grown, hops + 1
    return hops


@dataclass(frozen=True)
class _Problem:
    capable: np.ndarray
    place: np.ndarray
    duration: np.ndarray
    group: np.ndarray
    agent_place: np.ndarray
    agent_time: np.ndarray
    travel: np.ndarray
    rate: float  # -log(discount) / time_scale
    t0: float

    @cached_property
    def between(self) -> np.ndarray:  # item -> item travel
        travel: np.ndarray = self.travel[np.ix_(self.place, self.place)]
        return travel

    @cached_property
    def from_agent(self) -> np.ndarray:  # agent's place -> item travel
        travel: np.ndarray = self.travel[np.ix_(self.agent_place, self.place)]
        return travel

    def value(self, finish: np.ndarray) -> np.ndarray:
        return np.exp(-self.rate * (finish - self.t0))

    def timeline(self, i: int, path: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Start and finish of each item of agent ``i``'s path. A run of items of one
        group is one visit: one trip, one duration, the same start for every role."""
        start, finish = np.empty(len(path)), np.empty(len(path))
        here, t, g, s = self.agent_place[i], self.agent_time[i], None, 0.0
        for n, j in enumerate(path):
            if self.group[j] != g:
                s = t + self.travel[here, self.place[j]]
                t, here, g = s + self.duration[j], self.place[j], self.group[j]
            start[n], finish[n] = s, t
        return start, finish

    def gains(self, i: int, path: list[int], cols: np.ndarray) -> np.ndarray:
        """Marginal score (positions x items ``cols``) of inserting each item before
        ``path[n]`` (row n; the last row appends). The rest of the path is delayed by the
        shift of its first item's start, so its score is scaled by ``discount ** delay``."""
        p = np.asarray(path, dtype=np.int64)
        start, finish = self.timeline(i, path)
        t = self.agent_time[i : i + 1]
        to_item = np.empty((len(p) + 1, len(cols)))  # travel from the stop before slot n
        to_item[0], to_item[1:] = self.from_agent[i, cols], self.between[p[:, None], cols]
        joins = np.zeros(to_item.shape, dtype=bool)  # same group as the stop before
        joins[1:] = self.group[p][:, None] == self.group[cols]
        begin = np.where(joins, np.concatenate((t, start))[:, None],
                         np.concatenate((t, finish))[:, None] + to_item)
        end = begin + self.duration[cols]
        gain = self.value(end)
        if len(p):
            back = self.between[cols[:, None], p].T  # item -> path[n]
            delay = np.where(joins[1:], begin[:-1], end[:-1] + back) - start[:, None]
            rest = np.cumsum(self.value(finish)[::-1])[::-1]  # score of path[n:]
            gain[:-1] += np.expm1(-self.rate * delay) * rest[:, None]
        return gain


def _build(prob: _Problem, i: int, bundle: list[int], path: list[int], y: np.ndarray,
           z: np.ndarray, max_bundle: int) -> None:
    """Phase 1 for agent ``i``: grow its bundle greedily (``y``, ``z``: its own rows)."""
    # Bid warping, the standard fix for scores without diminishing marginal gain (DMG): a
    # bid is capped at the bid on the item added before it, so bids fall along the bundle
    # even where marginal scores rise (a second role of a group costs no trip; travel
    # without the triangle inequality). CBBA's convergence proof needs falling bids.
    cap = y[bundle[-1]] if bundle else np.inf
    free = prob.capable[i].copy()
    free[bundle] = False
    while len(bundle) < max_bundle and free.any():
        cols = np.flatnonzero(free)
        gain = prob.gains(i, path, cols)
        where = gain.argmax(axis=0)  # first best position
        score = gain[where, np.arange(len(cols))]
        bid = np.minimum(score, cap)
        yc, zc = y[cols], z[cols]
        can = (bid > yc) | ((bid == yc) & ((zc < 0) | (i < zc)))
        if not can.any():
            break
        k = int(np.argmax(np.where(can, score, -np.inf)))  # lowest index of the best
        j = int(cols[k])
        path.insert(int(where[k]), j)
        bundle.append(j)
        y[j] = cap = bid[k]
        z[j] = i
        free[j] = False


def _consensus(t: int, Y: np.ndarray, Z: np.ndarray, S: np.ndarray, slots: np.ndarray) -> None:
    """Phase 2 exchange, in place: each agent reads its neighbours' tables as sent in round
    ``t`` and applies the paper's Table I to each message in turn (slot r: every agent's
    r-th neighbour, vectorized over agents and items). Where both sides name a bidder this
    is max-consensus on ``y`` (ties: the lower winner index); plain max-consensus alone
    could never withdraw a bid that its agent has released, the time stamps ``S`` (round
    of the latest news of each agent) decide whose word on a winner is fresher."""
    ys, zs, ss = Y.copy(), Z.copy(), S.copy()
    for r in range(slots.shape[1]):
        rec = np.flatnonzero(slots[:, r] >= 0)
        snd = slots[rec, r]
        yk, zk, sk = ys[snd], zs[snd], ss[snd]
        yi, zi, si = Y[rec], Z[rec], S[rec]
        me, them = rec[:, None], snd[:, None]
        # time stamps, sender's (k_) and receiver's (i_), on the agent each thinks wins
        zk0, zi0 = np.maximum(zk, 0), np.maximum(zi, 0)
        row = np.arange(len(rec))[:, None]
        k_on_zk, i_on_zk, k_on_zi, i_on_zi = sk[row, zk0], si[row, zk0], sk[row, zi0], si[row, zi0]
        fk, fi = k_on_zk > i_on_zk, k_on_zi > i_on_zi  # the sender has fresher news
        beats = (yk > yi) | ((yk == yi) & (zk < zi))
        k_k, k_i, k_none = zk == them, zk == me, zk < 0  # whom the sender thinks wins
        k_m = ~(k_k | k_i | k_none)
        i_i, i_k, i_none = zi == me, zi == them, zi < 0  # whom the receiver thinks wins
        i_m = ~(i_i | i_k | i_none)
        same = zk == zi
        update = (k_k & ((i_i & beats) | i_k | (i_m & (fi | beats)) | i_none)
                  | k_m & ((i_i & fk & beats) | (i_k & fk) | (i_m & same & fk)
                           | (i_m & ~same & fk & (fi | beats)) | (i_none & fk))
                  | k_none & (i_k | (i_m & fi)))
        reset = (k_i & (i_k | (i_m & fi))
                 | k_m & ((i_k & ~fk) | (i_m & ~same & fi & (i_on_zk > k_on_zk))))
        Y[rec] = np.where(update, yk, np.where(reset, 0.0, yi))
        Z[rec] = np.where(update, zk, np.where(reset, -1, zi))
        S[rec] = np.maximum(si, sk)
        S[rec, snd] = t


def _release(i: int, bundle: list[int], path: list[int], y: np.ndarray, z: np.ndarray) -> None:
    """Drop the first item agent ``i`` was outbid on and everything added after it."""
    lost = next((n for n, j in enumerate(bundle) if z[j] != i), None)
    if lost is None:
        return
    for j in bundle[lost + 1:]:
        if z[j] == i:  # own bids built on the lost item (others' claims are still news)
            y[j], z[j] = 0.0, -1
    dropped = set(bundle[lost:])
    del bundle[lost:]
    path[:] = [j for j in path if j not in dropped]


def _settle(bundles: list[list[int]], paths: list[list[int]], Y: np.ndarray) -> None:
    """Without convergence: each item claimed twice stays with the larger bid (then the
    lower agent index); the others release it and what they added after it."""
    while True:
        claims: dict[int, list[int]] = {}
        for i, bundle in enumerate(bundles):
            for j in bundle:
                claims.setdefault(j, []).append(i)
        contested = next(((j, a) for j, a in claims.items() if len(a) > 1), None)
        if contested is None:
            return
        j, agents = contested
        keep = max(agents, key=lambda a: (Y[a, j], -a))
        for a in agents:
            if a != keep:
                dropped = set(bundles[a][bundles[a].index(j):])
                del bundles[a][bundles[a].index(j):]
                paths[a][:] = [i for i in paths[a] if i not in dropped]


def cbba(capable: ArrayLike, item_place: ArrayLike, item_duration: ArrayLike,
         item_group: ArrayLike, agent_place: ArrayLike, agent_time: ArrayLike,
         travel: ArrayLike, *, max_bundle: int | None = None,
         neighbours: ArrayLike | None = None, discount: float = 0.95,
         time_scale: float | None = None, max_rounds: int | None = None) -> CBBAResult:
    """Allocate items to agents with CBBA (see the module docstring).

    ``capable`` (agents x items) says who may win what; items of one ``item_group`` are the
    roles of one task (same place and duration): an agent holding several visits once.
    ``travel`` is indexed by ``item_place`` and ``agent_place``; agents are free at
    ``agent_time``. ``max_bundle``: most items per agent (None: no limit). ``neighbours``:
    symmetric, connected communication graph (None: everyone hears everyone).
    ``time_scale`` (None: the mean item duration plus the mean travel time between the
    places in use, or 1 where both are 0). ``max_rounds`` (None: ``2 * (n_items + 1) *
    diameter``, well above the paper's convergence bound of ``n_items * diameter``).
    """
    capable = _array("capable", capable, (None, None), "b")
    n_agents, n_items = capable.shape
    travel = _array("travel", travel, (None, None), "f")
    n_places = len(travel)
    if travel.shape != (n_places, n_places) or (travel < 0).any():
        raise ValueError(f"travel: expected a square matrix >= 0, got shape {travel.shape}")
    place = _array("item_place", item_place, (n_items,), "i")
    duration = _array("item_duration", item_duration, (n_items,), "f")
    group = _array("item_group", item_group, (n_items,), "i")
    agent_place = _array("agent_place", agent_place, (n_agents,), "i")
    agent_time = _array("agent_time", agent_time, (n_agents,), "f")
    for name, where in (("item_place", place), ("agent_place", agent_place)):
        if ((where < 0) | (where >= n_places)).any():
            raise ValueError(f"{name}: indices must lie in 0..{n_places - 1}")
    if (duration < 0).any():
        raise ValueError("item_duration: durations must be >= 0")
    _, first, inverse = np.unique(group, return_index=True, return_inverse=True)
    if (place != place[first][inverse]).any() or (duration != duration[first][inverse]).any():
        raise ValueError("item_group: the items of one group must share place and duration")
    max_bundle = n_items if max_bundle is None else operator.index(max_bundle)
    if max_bundle < 0:
        raise ValueError("max_bundle: must be >= 0")
    if not 0 < discount < 1:
        raise ValueError("discount: must lie in (0, 1)")
    if time_scale is None:
        used = np.unique(np.concatenate((place, agent_place)))
        hops = travel[np.ix_(used, used)][~np.eye(len(used), dtype=bool)]
        time_scale = (duration.mean() if n_items else 0.0) + (hops.mean() if hops.size else 0.0)
        time_scale = time_scale or 1.0  # nothing takes time: any scale ranks alike
    if not (np.isfinite(time_scale) and time_scale > 0):
        raise ValueError("time_scale: must be a finite number > 0")
    if neighbours is None:
        neighbours = ~np.eye(n_agents, dtype=bool)
    adjacent = _array("neighbours", neighbours, (n_agents, n_agents), "b")
    if (adjacent != adjacent.T).any():
        raise ValueError("neighbours: the communication graph must be symmetric")
    np.fill_diagonal(adjacent, False)
    diameter = _diameter(adjacent)
    if max_rounds is None:
        max_rounds = 2 * (n_items + 1) * max(diameter, 1)
    elif operator.index(max_rounds) < 1:
        raise ValueError("max_rounds: must be >= 1")

    t0 = float(agent_time.min()) if n_agents else 0.0
    prob = _Problem(capable, place, duration, group, agent_place, agent_time, travel,
                    -np.log(discount) / time_scale, t0)
    degree = adjacent.sum(axis=1)
    slots = np.full((n_agents, int(degree.max(initial=0))), -1)
    for i in range(n_agents):
        slots[i, :degree[i]] = np.flatnonzero(adjacent[i])
    Y, Z = np.zeros((n_agents, n_items)), np.full((n_agents, n_items), -1)
    S = np.zeros((n_agents, n_agents), dtype=np.int64)
    bundles: list[list[int]] = [[] for _ in range(n_agents)]
    paths: list[list[int]] = [[] for _ in range(n_agents)]
    stable, rounds, converged = 0, 0, n_items == 0 or n_agents == 0
    while not converged and rounds < max_rounds:
        rounds += 1
        before = Y.copy(), Z.copy(), [b.copy() for b in bundles]
        for i in range(n_agents):
            _build(prob, i, bundles[i], paths[i], Y[i], Z[i], max_bundle)
        S[np.diag_indices(n_agents)] = rounds  # each agent's news of itself is current
        _consensus(rounds, Y, Z, S, slots)
        for i in range(n_agents):
            _release(i, bundles[i], paths[i], Y[i], Z[i])
        same = (np.array_equal(Y, before[0]) and np.array_equal(Z, before[1])
                and bundles == before[2])
        stable = stable + 1 if same else 0
        # news travels one hop a round: quiet for a diameter of rounds means settled
        converged = stable >= max(diameter, 1)
    if not converged:
        _settle(bundles, paths, Y)

    winners, bids = np.full(n_items, -1), np.zeros(n_items)
    for i, bundle in enumerate(bundles):
        winners[bundle], bids[bundle] = i, Y[i, bundle]
    arrivals = [prob.timeline(i, path)[0].tolist() for i, path in enumerate(paths)]
    return CBBAResult(paths=[list(map(int, p)) for p in paths], arrivals=arrivals,
                      winners=winners, bids=bids, rounds=rounds, converged=converged)


class CbbaPlanner(PlansAhead):
    """The consensus-based bundle algorithm (:func:`cbba`) over plans carried out stop by
    stop (:mod:`socm.planners._plans`).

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

    name: ClassVar[str] = "cbba"

    def extend(self, view: FleetView, waiting: list[TaskView]) -> None:
        """One CBBA auction of the ``waiting`` tasks' roles, among the robots going."""
        agents = list(self.plans)
        free = {view.names[i] for i in range(len(view.names)) if view.free[i]}
        ends = [self.tail(view, n, free) for n in agents]
        roles = [(k, f) for k, task in enumerate(waiting) for f in task.needs]
        caps = [view.capabilities(n) for n in agents]
        rows = [view.index[n] for n in agents]
        may = [view.able(task)[rows] for task in waiting]  # by the action each does
        able = np.array([[c.get(f, 0.0) >= waiting[k].needs[f] and may[k][a]
                          for k, f in roles] for a, c in enumerate(caps)], bool)
        places = np.unique([*(p for p, _ in ends), *(task.place for task in waiting)])
        local = {int(p): i for i, p in enumerate(places)}
        won = cbba(able.reshape(len(agents), len(roles)),
                   [local[waiting[k].place] for k, _ in roles],
                   [waiting[k].duration for k, _ in roles], [k for k, _ in roles],
                   [local[p] for p, _ in ends], [t for _, t in ends],
                   view.travel_times(places, places))
        arrive = {(i, item): at for i, (path, times) in enumerate(zip(won.paths, won.arrivals,
                                                                     strict=True))
                  for item, at in zip(path, times, strict=True)}
        items_of: dict[int, list[int]] = {}
        for j, (k, _) in enumerate(roles):
            items_of.setdefault(k, []).append(j)
        planned = []
        for k, task in enumerate(waiting):
            items = items_of[k]
            if any(won.winners[j] < 0 for j in items):
                continue  # a role nobody can fill now: the next auction
            team = {int(won.winners[j]): arrive[int(won.winners[j]), j] for j in items}
            team = _without_spares(task, team, caps)
            planned.append((max(team.values()), task.id, k, [agents[i] for i in team]))
        for start, _, k, members in sorted(planned):
            self.add(waiting[k], members, start)  # they end where and when it does


def _without_spares(task: TaskView, team: dict[int, float],
                    caps: list[Mapping[str, float]]) -> dict[int, float]:
    """Drop members the others make spare, the latest to arrive first."""
    for i in sorted(team, key=lambda i: (-team[i], i)):
        rest = [caps[o] for o in team if o != i]
        if rest and capable(task.needs, rest)[1].any(axis=0).all():
            del team[i]
    return team
