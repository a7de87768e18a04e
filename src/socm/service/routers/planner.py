"""``/planner``: which planner decides for the fleet, and changing it."""

from __future__ import annotations

from fastapi import APIRouter

from ...planners import live_planners
from ..bodies import JsonRoute
from ..deps import Caller, Store, respond
from ..schemas import PlannerIn, PlannerOut

router = APIRouter(prefix="/planner", tags=["planner"], route_class=JsonRoute)


def _planner(fleet) -> dict:
    return {"planner": fleet.planner_name, "planners": live_planners()}


@router.get("", response_model=PlannerOut)
async def get_planner(store: Store, who: Caller):
    return respond(await store.run(store.read, lambda fleet, now: _planner(fleet)))


@router.put("", response_model=PlannerOut)
async def put_planner(body: PlannerIn, store: Store, who: Caller):
    """Decide with another planner from now on (every process of the fleet switches):
    tasks in flight keep their robots, the queue is decided anew."""
    who.require("admin", "changing the planner")

    def command(fleet, now):
        events = fleet.use_planner(body.planner, now, by=who.name)
        return _planner(fleet), events

    return respond(await store.commit(command))
