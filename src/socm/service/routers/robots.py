"""``/robots``: the fleet's robots and their reports."""

from __future__ import annotations

from fastapi import APIRouter, Response, status

from ..bodies import JsonRoute
from ..deps import Caller, RobotName, Store, respond
from ..schemas import RobotIn, RobotOut, RobotStateIn, VehicleOut, robot_out
from . import vda

router = APIRouter(prefix="/robots", tags=["robots"], route_class=JsonRoute)


def _robot(fleet, name: str, now: float) -> dict:
    return robot_out(fleet.robot(name), now, fleet.heartbeat_timeout)


@router.get("", response_model=list[RobotOut] | list[VehicleOut])
async def list_robots(store: Store, who: Caller, unbound: bool = False):
    """The fleet's robots; with ``unbound=true``, the VDA 5050 vehicles seen that no
    robot is (they get no work until bound: ``POST /robots`` with ``vda``)."""
    if unbound:
        return respond(await store.run(lambda: vda.unbound(store, store.clock())))
    robots, seq = await store.run(store.read, lambda fleet, now: ([
        robot_out(r, now, fleet.heartbeat_timeout) for r in fleet.robots.values()], fleet.seq))
    return respond(robots, seq=seq)


@router.post("", response_model=RobotOut, status_code=status.HTTP_201_CREATED)
async def register_robot(body: RobotIn, store: Store, who: Caller):
    who.require("admin", "registering a robot")

    def command(fleet, now):
        events = fleet.register_robot(
            body.name, body.capabilities, now, status=body.status, battery=body.battery,
            location=body.location.model_dump() if body.location else None,
            vda=body.vda.model_dump() if body.vda else None)
        return _robot(fleet, events[0].robot, now), events

    return respond(await store.commit(command, beat=body.name),
                   status.HTTP_201_CREATED)


@router.get("/{name:path}", response_model=RobotOut)
async def get_robot(name: RobotName, store: Store, who: Caller):
    return respond(await store.run(store.read, lambda fleet, now: _robot(fleet, name, now)))


@router.delete("/{name:path}", status_code=status.HTTP_204_NO_CONTENT)
async def remove_robot(name: RobotName, store: Store, who: Caller):
    who.require("admin", "removing a robot")
    await store.commit(lambda fleet, now: (None, fleet.remove_robot(name, now)))
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.put("/{name:path}/state", response_model=RobotOut)
async def report_state(name: RobotName, body: RobotStateIn, store: Store, who: Caller):
    """A robot's report, and its heartbeat: send one at least every heartbeat timeout."""
    if not who.is_robot(name):
        who.require("admin", f"reporting the state of robot '{name}'")
    return respond(await store.report_async(
        name, status=body.status, battery=body.battery,
        location=body.location.model_dump() if body.location else None,
        capabilities=body.capabilities))
