"""``/me``: who a token is, so a client can enable what its role may do."""

from __future__ import annotations

from fastapi import APIRouter

from ..bodies import JsonRoute
from ..deps import Caller, respond
from ..schemas import CallerOut

router = APIRouter(tags=["tokens"], route_class=JsonRoute)


@router.get("/me", response_model=CallerOut)
async def who_am_i(who: Caller):
    return respond({"name": who.name, "role": who.role, "robot": who.robot})
