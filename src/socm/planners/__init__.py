"""Planners: who does which task, for the live fleet and the simulator alike.

A planner reads a :class:`~socm.planners.base.FleetView` and answers a
:class:`~socm.planners.base.Plan` (:mod:`socm.planners.base`). :data:`PLANNERS`
maps a name to its class; adding a planner is one module here and one line in
it.

- ``ranked``: the live fleet's default; each task to its best free robot by the
  map's ranking, as its policy says (:mod:`~socm.planners.ranked`);
- ``socm``: the map's coverage, then the soonest start, with coalitions, holding a
  task for busy robots that will be there sooner (:mod:`~socm.planners.online`);
- ``greedy``: the smallest team of free robots, soonest first (same module);
- ``ssi``: a sequential single-item auction over plans (:mod:`~socm.planners.auction`);
- ``cbba``: the consensus-based bundle algorithm over plans (:mod:`~socm.planners.cbba`);
- ``milp``: the exact static optimum, followed stop by stop; static instances only
  (:mod:`~socm.planners.milp`).
"""

from __future__ import annotations

from ..core.errors import InputError, Loc
from .auction import AuctionPlanner
from .base import (
    Action,
    Assign,
    FleetView,
    GoAhead,
    Plan,
    PlanContext,
    Planner,
    Refuse,
    TaskView,
)
from .cbba import CbbaPlanner
from .milp import MilpPlanner
from .online import GreedyPlanner, SocmPlanner
from .ranked import RankedPlanner

__all__ = ["DEFAULT", "PLANNERS", "Action", "Assign", "FleetView", "GoAhead", "Plan",
           "PlanContext", "Planner", "Refuse", "TaskView", "make_planner"]

PLANNERS: dict[str, type[Planner]] = {
    "ranked": RankedPlanner,
    "socm": SocmPlanner,
    "greedy": GreedyPlanner,
    "ssi": AuctionPlanner,
    "cbba": CbbaPlanner,
    "milp": MilpPlanner,
}
#: The live fleet's planner unless told otherwise.
DEFAULT = "ranked"


def make_planner(name: str, context: PlanContext | None = None, *, live: bool = False,
                 loc: Loc = ("planner",)) -> Planner:
    """A new planner ``name`` (one of :data:`PLANNERS`); with ``live``, only one that can
    run a live fleet."""
    cls = PLANNERS.get(name) if isinstance(name, str) else None
    if cls is None:
        raise InputError(f"unknown planner {name!r}: one of {', '.join(PLANNERS)}", loc,
                         code="invalid_choice")
    if live and not cls.live:
        raise InputError(f"the {name} planner plans static instances only (an MRTA file, "
                         "every task there at time 0): use it with socm simulate; a live "
                         f"fleet runs one of {', '.join(live_planners())}", loc,
                         code="invalid_choice")
    return cls(context)


def live_planners() -> list[str]:
    """The planners that can run a live fleet."""
    return [name for name, cls in PLANNERS.items() if cls.live]
