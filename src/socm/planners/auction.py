"""The ``ssi`` planner: a sequential single-item auction over plans carried out stop by
stop (:mod:`socm.planners._plans`).

The waiting tasks are auctioned one at a time: for each, the robots that
together cover it at the least cost bid (a robot's cost: the time it could be
there, after what it already won, travel included); the task whose team would
finish it soonest (the higher priority first) is won and appended to its
members' plans, and the auction goes on. A failed robot's tasks are auctioned
again. (Koenig, Tovey, Lagoudakis et al., "The Power of Sequential
Single-Item Auctions for Agent Coordination", AAAI 2006.)
"""

from __future__ import annotations

from typing import ClassVar

from ._plans import PlansAhead
from ._teams import capable, soonest_team
from .base import FleetView, TaskView

__all__ = ["AuctionPlanner"]


class AuctionPlanner(PlansAhead):
    """A sequential single-item auction (:mod:`socm.planners.auction`)."""

    name: ClassVar[str] = "ssi"

    def extend(self, view: FleetView, waiting: list[TaskView]) -> None:
        free = {view.names[i] for i in range(len(view.names)) if view.free[i]}
        ends = {n: self.tail(view, n, free) for n in self.plans}
        while waiting:
            best = None
            for task in waiting:
                eta = {n: at + view.travel_time(place, task.place)
                       for n, (place, at) in ends.items()}
                may = view.able(task)
                order = [n for _, n in sorted((at, n) for n, at in eta.items())
                         if may[view.index[n]]]
                need, able = capable(task.needs, [view.capabilities(n) for n in order])
                robots = soonest_team(need, able, order)
                if robots is None:
                    continue
                start = max(eta[n] for n in robots)
                key = (-task.priority, start + task.duration, len(robots), task.id)
                if best is None or key < best[0]:
                    best = (key, task, robots, start)
            if best is None:
                return
            _, task, robots, start = best
            self.add(task, robots, start)
            for n in robots:  # only the winners' plans end elsewhere now
                ends[n] = (task.place, start + task.duration)
            waiting.remove(task)
