"""``/vda``: what the fleet's VDA 5050 session sees: the vehicles on the network (bound
to a robot or not) and the messages it dropped, as its leading process last wrote
them (any process answers)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter

from ..bodies import JsonRoute
from ..deps import Caller, Store, respond
from ..schemas import VdaOut

router = APIRouter(prefix="/vda", tags=["vda"], route_class=JsonRoute)
#: Seconds after which what the leader wrote is old: no process leads the session.
FRESH = 5.0


def vda_view(store: Any, now: float) -> dict[str, Any]:
    seen = store.transport("vda")
    if seen is None:
        return {"session": "none", "leader": None, "updated": None, "received": 0, "dropped": {},
                "vehicles": []}
    updated, data = seen
    return {"session": "live" if now - updated <= FRESH else "lost",
            "leader": data.get("leader"),
            "updated": round(updated * 1000), "received": data.get("received", 0),
            "dropped": data.get("dropped", {}), "vehicles": data.get("vehicles", [])}


def unbound(store: Any, now: float) -> list[dict[str, Any]]:
    """The vehicles seen that no robot is: they get no work."""
    return [v for v in vda_view(store, now)["vehicles"] if v.get("robot") is None]


@router.get("", response_model=VdaOut)
async def get_vda(store: Store, who: Caller):
    """``session``: ``live`` (a process holds it and wrote lately), ``lost`` (none wrote
    for 5 s) or ``none`` (never, or no ``--mqtt``)."""
    return respond(await store.run(lambda: vda_view(store, store.clock())))


__all__ = ["FRESH", "router", "unbound", "vda_view"]
