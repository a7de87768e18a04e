"""The exact optimum of a static instance (makespan), with SciPy's ``milp`` (HiGHS), and
the ``milp`` planner that follows it (:class:`MilpPlanner`).

The model is the problem class of Aswale et al. 2023, written here:

- ``x[k, i, j]`` (binary): robot ``k`` goes from location ``i`` to ``j``. Every
  robot leaves the start depot once and reaches the end depot once; into a
  task and out of it the same number of times, at most once (``v[k, t]``, the
  robot visits ``t``).
- Coalitions: for every skill ``s`` a task ``t`` needs, at least one member has
  it. ``e[t, s]`` (binary) is 1 when two or more members have ``s``; every
  member must have a needed skill that is not in excess (no redundant members).
- Time: ``S[t]`` is when task ``t`` starts, for all its members together; if
  robot ``k`` goes ``i -> j``, ``S[j] >= S[i] + T_e[i] + T_t[i, j]`` (big-M
  when it does not). Execution times are positive, so a route has no loop.
  ``E[k]`` is the robot's arrival at the end depot; the makespan ``C`` is the
  largest. Precedence ``a -> b``: ``S[b] >= S[a] + T_e[a]``.

The horizon (and big-M) is that of the serial schedule, which always exists:
one task after another by a minimal covering team, ``sum(T_e) + (n + 1) *
max(T_t)``.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..core.errors import InputError
from ..io.mrta import MRTAInstance
from .auction import AuctionPlanner
from .base import PlanContext

__all__ = ["MILPResult", "MilpPlanner", "solve_milp"]


@dataclass(frozen=True)
class MILPResult:
    """``status``: ``optimal`` (proven), ``feasible`` (the time limit came first) or
    ``none``; the makespan, the routes (tasks per robot, in order) and the starts."""

    status: str
    makespan: float | None
    routes: list[list[int]] | None
    starts: dict[int, float] | None
    seconds: float
    bound: float | None = None  # the best lower bound HiGHS proved


class _Model:
    """Columns by name and rows as sparse triplets: the bookkeeping of a MILP."""

    def __init__(self) -> None:
        self.lower: list[float] = []
        self.upper: list[float] = []
        self.integral: list[int] = []
        self.rows: list[int] = []
        self.cols: list[int] = []
        self.vals: list[float] = []
        self.lo: list[float] = []
        self.hi: list[float] = []

    def add(self, count: int, lower: float, upper: float, integral: bool) -> np.ndarray:
        first = len(self.lower)
        self.lower += [lower] * count
        self.upper += [upper] * count
        self.integral += [int(integral)] * count
        return np.arange(first, first + count)

    def row(self, terms: list[tuple[int, float]], lo: float, hi: float) -> None:
        r = len(self.lo)
        for c, v in terms:
            self.rows.append(r)
            self.cols.append(int(c))
            self.vals.append(float(v))
        self.lo.append(lo)
        self.hi.append(hi)


def solve_milp(instance: MRTAInstance, time_limit: float = 60.0) -> MILPResult:
    """The makespan-optimal coalitions and routes of ``instance`` (see the module)."""
    from scipy.optimize import Bounds, LinearConstraint, milp
    from scipy.sparse import coo_matrix

    if not (isinstance(time_limit, int | float) and 0 < time_limit < float("inf")):
        raise InputError(f"time_limit must be a number of seconds > 0, got {time_limit!r}",
                         ("time_limit",), code="out_of_range")
    started = time.perf_counter()
    n, K = instance.n_tasks, instance.n_robots
    Q, R, T_e, T_t = instance.Q, instance.R, instance.T_e, instance.T_t
    end, tasks = n + 1, range(1, n + 1)
    horizon = float(T_e.sum() + (n + 1) * T_t.max())
    m = _Model()
    arcs = [(i, j) for i in range(n + 1) for j in range(1, n + 2) if i != j]
    x: dict[tuple[int, int, int], int] = {}
    for k in range(K):
        for (i, j), c in zip(arcs, m.add(len(arcs), 0, 1, True), strict=True):
            x[k, i, j] = c
    needed = [(t, s) for t in tasks for s in np.flatnonzero(R[t])]
    excess = dict(zip(needed, m.add(len(needed), 0, 1, True), strict=True))
    S = dict(zip(tasks, m.add(n, 0, horizon, False), strict=True))
    E = m.add(K, 0, horizon, False)
    C = m.add(1, 0, horizon, False)[0]

    def into(k: int, t: int) -> list[tuple[int, float]]:
        return [(x[k, i, t], 1.0) for i in range(n + 1) if i != t]

    for k in range(K):
        m.row([(x[k, 0, j], 1.0) for j in range(1, n + 2)], 1, 1)   # leaves the depot once
        m.row([(x[k, i, end], 1.0) for i in range(n + 1)], 1, 1)    # and arrives once
        for t in tasks:
            out = [(x[k, t, j], -1.0) for j in range(1, n + 2) if j != t]
            m.row(into(k, t) + out, 0, 0)                             # in = out
            m.row(into(k, t), 0, 1)                                   # at most once
    for (t, s), e in excess.items():
        holders = [k for k in range(K) if Q[k, s]]
        count = [term for k in holders for term in into(k, t)]
        m.row(count, 1, np.inf)                                       # the skill is there
        m.row(count + [(e, -(len(holders) - 1))], -np.inf, 1)         # 2+ holders -> excess
        m.row(count + [(e, -2.0)], 0, np.inf)                         # excess -> 2+ holders
    for k in range(K):
        for t in tasks:
            useful = [s for s in np.flatnonzero(R[t]) if Q[k, s]]
            # a member has a needed skill not in excess: v + sum(e) <= |useful|
            m.row(into(k, t) + [(excess[t, s], 1.0) for s in useful], -np.inf, len(useful))
    for k in range(K):
        for i, j in arcs:
            # S[j] (or E[k]) >= S[i] + T_e[i] + T_t[i, j] - M (1 - x): M as small as it
            # can be while S stays within the horizon (the LP bound is only as good)
            step = T_e[i] + T_t[i, j]
            M = (horizon if i else 0.0) + step
            later = E[k] if j == end else S[j]
            m.row([(later, 1.0), *([(S[i], -1.0)] if i else []), (x[k, i, j], -M)],
                  step - M, np.inf)
        # a robot is back no sooner than its work and travel add up to (the LP bound)
        m.row([(E[k], 1.0), *[(x[k, i, j], -(T_e[i] + T_t[i, j])) for i, j in arcs]],
              0, np.inf)
        m.row([(C, 1.0), (E[k], -1.0)], 0, np.inf)
    for a, b in instance.precedence:
        m.row([(S[b], 1.0), (S[a], -1.0)], T_e[a], np.inf)
    cost = np.zeros(len(m.lower))
    cost[C] = 1.0
    A = coo_matrix((m.vals, (m.rows, m.cols)), shape=(len(m.lo), len(m.lower))).tocsr()
    with _quiet_stdout():
        result = milp(cost, constraints=LinearConstraint(A, m.lo, m.hi),
                      integrality=np.array(m.integral), bounds=Bounds(m.lower, m.upper),
                      options={"time_limit": float(time_limit), "disp": False})
    seconds = time.perf_counter() - started
    if result.x is None:
        return MILPResult("none", None, None, None, seconds)
    status = "optimal" if result.status == 0 else "feasible"
    chosen = result.x > 0.5
    routes: list[list[int]] = []
    for k in range(K):
        route: list[int] = []
        here = 0
        while True:
            here = next(j for j in range(1, n + 2) if j != here and chosen[x[k, here, j]])
            if here == end:
                break
            route.append(here)
        routes.append(route)
    bound = getattr(result, "mip_dual_bound", None)
    return MILPResult(status, float(result.x[C]), routes,
                      {t: float(result.x[S[t]]) for t in tasks}, seconds,
                      None if bound is None else float(bound))


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """HiGHS prints a line of its own to the process's stdout now and then, even with
    ``disp`` off (seen with SciPy 1.17): it would corrupt a ``--json`` answer, so the
    solve runs with file descriptor 1 on /dev/null."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


class MilpPlanner(AuctionPlanner):
    """The static optimum (:func:`solve_milp`) of the instance it is given, followed stop
    by stop (:mod:`socm.planners._plans`); after a failure the tasks it leaves without
    a plan are auctioned as ``ssi`` does (the optimum was for the fleet as it was).
    It plans static instances only, so it cannot run a live fleet."""

    name: ClassVar[str] = "milp"
    live: ClassVar[bool] = False

    def __init__(self, context: PlanContext | None = None) -> None:
        super().__init__(context)
        instance = self.context.instance
        if instance is None:
            raise InputError("the milp planner solves static instances (an MRTA file, every "
                             "task there at time 0): use it with socm simulate, not on a "
                             "live fleet", ("planner",), code="invalid_choice")
        best = solve_milp(instance, time_limit=self.context.time_limit)
        self.status = best.status
        routes = best.routes or [[]] * instance.n_robots
        self.plans = {name: [f"task_{t}" for t in route]
                      for name, route in zip(instance.robots, routes, strict=True)}
        self.durations = {f"task_{t}": float(instance.T_e[t])
                          for t in range(1, instance.n_tasks + 1)}
