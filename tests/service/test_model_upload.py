"""A model upload decides, before it is acknowledged, what becomes of open tasks the new
model cannot serve: refused (409, naming them), or those tasks failed with the reason;
never a fleet whose later, unrelated writes fail."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from service_helpers import Clock

import socm
from socm.service import FleetStore, create_app


@pytest.fixture(scope="module")
def without_door(tmp_path_factory):
    """The paper's model, trained without its Door task (the same features)."""
    data = socm.load_scenario("paper").to_data()
    data["tasks"] = [t for t in data["tasks"] if t["id"] != "Door"]
    path = tmp_path_factory.mktemp("models") / "no-door.npz"
    socm.SOCM(random_state=0).fit(socm.Scenario.model_validate(data)).save(path)
    return path.read_bytes()


@pytest.fixture
def fleet(tmp_path, paper_file):
    store = FleetStore(f"sqlite:///{tmp_path / 'fleet.db'}", clock=Clock())
    admin = {"Authorization": f"Bearer {store.open(paper_file.read_bytes())}"}
    with TestClient(create_app(store, sweep_every=3600)) as http:
        queued = http.post("/tasks", headers=admin, json={"task": "Door"}).json()
        assert queued["status"] == "queued"  # every robot offline
        yield http, admin, queued["booking"]["id"]
    store.close()


def _put(http, admin, data, query=""):
    return http.put(f"/model{query}", content=data,
                    headers={**admin, "Content-Type": "application/octet-stream"})


def test_a_model_that_cannot_serve_an_open_task_is_refused_naming_it(fleet, without_door):
    http, admin, door = fleet
    r = _put(http, admin, without_door)
    assert r.status_code == 409
    body = r.json()
    assert body["code"] == "conflict" and body["loc"] == ["model"]
    assert f"open tasks: {door} (unknown task 'Door'" in body["message"]
    assert http.get("/model", headers=admin).json()["model_id"] == 1  # nothing changed
    assert http.get(f"/tasks/{door}", headers=admin).json()["status"] == "queued"


def test_on_conflict_fail_fails_those_tasks_and_the_fleet_goes_on(fleet, without_door):
    http, admin, door = fleet
    r = _put(http, admin, without_door, "?on_conflict=fail")
    assert r.status_code == 200 and r.json()["model_id"] == 2
    failed = http.get(f"/tasks/{door}", headers=admin).json()
    assert failed["status"] == "failed"
    assert failed["reason"].startswith("the new model cannot serve it (unknown task 'Door'")
    # later, unrelated writes work: a robot reports, a task is taken and dispatched
    assert http.put("/robots/Robot%20%232/state", headers=admin,
                    json={"status": "idle"}).status_code == 200
    pu = http.post("/tasks", headers=admin, json={"task": "PU"})
    assert pu.status_code == 201 and pu.json()["status"] == "dispatched"
    assert _put(http, admin, without_door, "?on_conflict=later").status_code == 422
