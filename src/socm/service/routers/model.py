"""``/model``: the model the fleet allocates with, and replacing it."""

from __future__ import annotations

import asyncio
from typing import Annotated, Literal

import numpy as np
from fastapi import APIRouter, Query, Request

from ...fleet import FleetError
from ...io.modelfile import read_model_bytes
from ..bodies import JsonRoute
from ..deps import Caller, Store, respond
from ..schemas import AllocationOut, ModelOut, QueryIn

router = APIRouter(prefix="/model", tags=["model"], route_class=JsonRoute)
#: Largest model file PUT /model takes (compressed; see socm.io.modelfile for unpacked).
MAX_UPLOAD = 256 * 1024 * 1024


def describe(model, model_id: int | None) -> dict:
    """The lattice as a dashboard draws it (an ensemble: its first map), with the
    domains of the live fleet."""
    first = model.members[0]
    scn = first.scenario_
    rows, cols = first.lattice_shape
    robots = [r.name for r in scn.robots]
    owned = len(robots) > 0
    near = first.robot_distances_[np.arange(len(first.labels_)), first.domains_] if owned \
        else [None] * len(first.labels_)
    units = [{"task": scn.tasks[int(t)].id, "robot": robots[int(d)] if owned else None,
              "robot_distance": None if r is None else float(r)}
             for t, d, r in zip(first.labels_, first.domains_, near, strict=True)]
    qe = first.quantization_error()
    return {"model_id": model_id, "format": model.file_format, "params": model.get_params(),
            "features": list(scn.feature_names), "tasks": list(scn.task_ids),
            "robots": robots, "rows": rows, "cols": cols, "units": units,
            "task_bmus": {task.id: [int(b) // cols, int(b) % cols]
                          for task, b in zip(scn.tasks, first.task_bmus_, strict=True)},
            "quantization_error": qe}


@router.get("", response_model=ModelOut)
async def get_model(store: Store, who: Caller):
    return respond(await store.run(store.read, lambda fleet, now: describe(
        fleet.live_model(), store.model_id)))


@router.put("", response_model=ModelOut,
            openapi_extra={"requestBody": {"required": True, "content": {
                "application/octet-stream": {"schema": {"type": "string",
                                                        "format": "binary"}}}}})
async def put_model(request: Request, store: Store, who: Caller,
                    on_conflict: Annotated[Literal["refuse", "fail"], Query(
                        description="open tasks the new model cannot serve (a learned "
                                    "task it lacks): refuse the model (409, naming them) "
                                    "or fail them")] = "refuse"):
    """Upload a model file (the bytes ``socm train`` wrote); it is validated, and the
    fleet switches to it at once. Tasks in flight keep their assignments."""
    who.require("admin", "replacing the model")
    data = await request.body()
    label = f"uploaded by {who.name}"
    # checked apart from the event loop: a large model takes seconds to read
    model = await asyncio.to_thread(read_model_bytes, data, label)
    await store.run(store.switch_model, data, label, model, on_conflict)
    return respond(await store.run(store.read, lambda fleet, now: describe(
        fleet.live_model(), store.model_id)))


@router.post("/allocate", response_model=AllocationOut)
async def ask_the_map(body: QueryIn, store: Store, who: Caller):
    """Ask the map, dispatching nothing: the query's BMU, its recalled requirements,
    and the ranking of the fleet's robots (all registered ones, busy or not)."""
    query = body.query()

    def view(fleet, now):
        if not fleet.robots:
            raise FleetError("the fleet has no robots to rank: register one first",
                             ("robots",), code="conflict")
        return fleet.live_model().allocate(query, policy=body.policy).to_dict()

    return respond(await store.run(store.read, view))
