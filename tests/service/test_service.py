"""The fleet service over HTTP, in process: tokens and roles, the paper's tasks, errors
as data, the event log, model uploads, restarts, the schema of the database, settings."""

from __future__ import annotations

import json
import threading
import time

import httpx
import numpy as np
import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient
from service_helpers import PAPER_ROBOTS, Clock

import socm
from socm.service import FleetStore, create_app
from socm.service.migrations import upgrade


@pytest.fixture(scope="module")
def model_files(tmp_path_factory):
    root = tmp_path_factory.mktemp("models")
    files = {}
    for name, seed, scenario in (("paper", 0, "paper"), ("paper5", 5, "paper"),
                                 ("field", 0, "field")):
        files[name] = root / f"{name}.npz"
        socm.SOCM(random_state=seed).fit(scenario).save(files[name])
    return files


class Service:
    """An app over a store on a test clock, with one token per role."""

    def __init__(self, db: str, model_file, heartbeat_timeout: float = 30.0):
        self.clock = Clock()
        self.store = FleetStore(db, heartbeat_timeout, clock=self.clock)
        self.admin = self.store.open(model_file.read_bytes(), "paper.npz")
        self.tokens = {"admin": self.admin}
        for role in ("viewer", "operator"):
            self.tokens[role] = self.store.create_token(role)
        for name in PAPER_ROBOTS:
            self.tokens[name] = self.store.create_token("robot", name)
        self.http = TestClient(create_app(self.store, sweep_every=3600))
        self.http.__enter__()

    def as_(self, who: str) -> dict:
        return {"Authorization": f"Bearer {self.tokens[who]}"}

    def call(self, method: str, path: str, who: str = "admin", **kw) -> httpx.Response:
        headers = {**self.as_(who), **kw.pop("headers", {})}
        return self.http.request(method, path.replace("#", "%23"), headers=headers, **kw)

    def online(self, *names: str) -> None:
        for name in names or PAPER_ROBOTS:
            r = self.call("PUT", f"/robots/{name}/state", name, json={"status": "idle"})
            assert r.status_code == 200, r.text

    def close(self) -> None:
        self.http.__exit__(None, None, None)
        self.store.close()


@pytest.fixture
def service(tmp_path, model_files):
    svc = Service(f"sqlite:///{tmp_path / 'fleet.db'}", model_files["paper"])
    yield svc
    svc.close()


def error(r: httpx.Response, status: int) -> dict:
    assert r.status_code == status, r.text
    body = r.json()
    assert set(body) == {"code", "loc", "message"}
    return body


# -- tokens and roles ----------------------------------------------------------------------
def test_every_endpoint_but_health_needs_a_known_token(service):
    assert service.http.get("/health").json() == {"status": "ok"}
    for method, path in (("GET", "/robots"), ("GET", "/tasks"), ("POST", "/tasks"),
                         ("GET", "/model"), ("GET", "/events"), ("GET", "/tasks/task-1")):
        r = service.http.request(method, path)
        assert error(r, 401)["code"] == "unauthorized"
        assert r.headers["www-authenticate"] == "Bearer"
        r = service.http.request(method, path, headers={"Authorization": "Bearer socm_nope"})
        assert error(r, 401)["message"] == "the token is not known to this service"


def test_roles_rank_and_robot_tokens_speak_for_their_robot(service):
    service.online()
    assert error(service.call("POST", "/tasks", "viewer", json={"task": "Door"}),
                 403)["code"] == "forbidden"
    door = service.call("POST", "/tasks", "operator", json={"task": "Door"}).json()
    assert door["assigned_to"] == ["Robot #2"] and door["booking"]["requester"] == "operator"
    # a robot reports only its own state, and moves only its own tasks
    assert error(service.call("PUT", "/robots/Robot #1/state", "Robot #2",
                              json={"status": "idle"}), 403)["code"] == "forbidden"
    assert error(service.call("POST", f"/tasks/{door['booking']['id']}/start", "Robot #1"),
                 403)["code"] == "forbidden"
    started = service.call("POST", f"/tasks/{door['booking']['id']}/start", "Robot #2").json()
    assert started["status"] == "underway"
    assert error(service.call("POST", "/robots", "operator",
                              json={"name": "R4", "capabilities": ["Land"]}), 403)
    assert error(service.call("POST", f"/tasks/{door['booking']['id']}/cancel", "Robot #2"),
                 403)
    assert service.call("GET", "/tasks", "Robot #3").status_code == 200  # robots read


def test_tokens_are_stored_only_as_hashes(service, tmp_path):
    with service.store.read_engine.connect() as conn:
        stored = [row.hash for row in conn.execute(sa.text("SELECT hash FROM tokens"))]
    assert len(stored) == 2 + 1 + 3 and all(len(h) == 64 for h in stored)
    raw = b"".join(p.read_bytes() for p in tmp_path.glob("fleet.db*"))
    assert all(t.encode() not in raw for t in service.tokens.values())


# -- the fleet over HTTP -------------------------------------------------------------------
def test_the_paper_walkthrough_door_goes_to_robot_2_and_moves_when_it_drops(service):
    robots = service.call("GET", "/robots").json()
    assert [(r["name"], r["status"]) for r in robots] == [(n, "offline") for n in PAPER_ROBOTS]
    # nobody is online: the task waits
    waiting = service.call("POST", "/tasks", json={"task": "Door"})
    assert waiting.status_code == 201 and waiting.json()["status"] == "queued"
    service.online("Robot #2", "Robot #1", "Robot #3")  # it goes to the first one free
    door = service.call("GET", "/tasks/task-1").json()
    assert door["status"] == "dispatched" and door["assigned_to"] == ["Robot #2"]
    assert door["booking"]["id"] == "task-1" and door["coverage"] == pytest.approx(5 / 7)
    assert [r["robot"] for r in door["ranking"]][0] == "Robot #2"
    moved = service.call("PUT", "/robots/Robot #2/state", "Robot #2",
                         json={"status": "offline"})
    assert moved.json()["task_id"] is None
    door = service.call("GET", "/tasks/task-1").json()
    assert door["status"] == "dispatched" and door["assigned_to"] == ["Robot #1"]
    assert door["reason"] == "dispatched"
    events = [e for e in service.store.events_after(0) if e["task"] == "task-1"]
    assert [e["type"] for e in events] == ["task_submitted", "task_dispatched",
                                           "task_requeued", "task_dispatched"]
    assert events[2]["reason"] == "robot 'Robot #2' is offline"


def test_a_request_id_makes_a_retry_safe(service):
    service.online()
    first = service.call("POST", "/tasks", "operator", json={"task": "Door",
                                                             "request_id": "r-1"})
    again = service.call("POST", "/tasks", "operator", json={"task": "Door",
                                                             "request_id": "r-1"})
    assert (first.status_code, again.status_code) == (201, 200)
    assert again.json() == first.json()
    assert len(service.call("GET", "/tasks").json()) == 1


def test_a_request_id_reused_with_another_body_is_a_conflict_naming_it(service):
    service.online()
    first = service.call("POST", "/tasks", "operator", json={
        "requires": {"Arm": 1, "Camera": 0.5}, "request_id": "r-1", "labels": ["a"]})
    assert first.status_code == 201
    same = service.call("POST", "/tasks", "admin", json={  # features in another order
        "requires": {"Camera": 0.5, "Arm": 1.0}, "labels": ["a"], "request_id": "r-1"})
    assert same.status_code == 200 and same.json() == first.json()
    for changed, field in (({"requires": ["Arm"]}, "query"), ({"task": "Door"}, "query"),
                           ({"policy": "coalition"}, "policy"), ({"priority": 1}, "priority"),
                           ({"labels": []}, "labels"), ({"duration": 3}, "duration"),
                           ({"location": {"x": 0, "y": 0}}, "location")):
        body = {"requires": {"Arm": 1, "Camera": 0.5}, "labels": ["a"], **changed}
        if "task" in changed:
            del body["requires"]
        found = error(service.call("POST", "/tasks", "operator",
                                   json={**body, "request_id": "r-1"}), 409)
        assert (found["code"], found["loc"]) == ("conflict", ["request_id"])
        assert found["message"].startswith(
            f"request_id 'r-1' was used for task 'task-1' with another {field}")
    assert len(service.call("GET", "/tasks").json()) == 1


def test_a_client_that_timed_out_retries_with_the_same_id_and_books_once(service,
                                                                          monkeypatch):
    """The issue's case: the service made the task, the answer never came back."""
    monkeypatch.setattr("socm.client.RETRY_DELAY", 0.0)
    lost = []

    def answer_lost(request: httpx.Request) -> httpx.Response:
        r = service.http.request(request.method, request.url.path, content=request.content,
                                 headers=request.headers)
        if not lost:
            lost.append(r)
            raise httpx.ReadTimeout("timed out", request=request)
        return httpx.Response(r.status_code, headers=r.headers, content=r.content)

    from socm.client import FleetClient

    with FleetClient("http://testserver", service.tokens["operator"],
                     transport=httpx.MockTransport(answer_lost)) as client:
        task = client.submit_task(task="Door")
    assert lost[0].status_code == 201 and task == lost[0].json()
    assert task["booking"]["request_id"] is not None
    assert [t["booking"]["id"] for t in service.call("GET", "/tasks").json()] == ["task-1"]


def test_ended_tasks_past_the_memory_bound_are_served_from_the_log(tmp_path, model_files,
                                                                     monkeypatch):
    monkeypatch.setattr("socm.service.store.KEEP_FINISHED", 2)
    svc = Service(f"sqlite:///{tmp_path / 'fleet.db'}", model_files["paper"])
    try:
        svc.online("Robot #2")
        ended = []
        for i in range(4):
            made = svc.call("POST", "/tasks", "operator",
                            json={"task": "Door", "request_id": f"r-{i}"}).json()
            done = svc.call("POST", f"/tasks/{made['booking']['id']}/complete", "Robot #2")
            ended.append(done.json())
        assert [t["booking"]["id"] for t in svc.call("GET", "/tasks").json()] == \
            ["task-3", "task-4"]  # lists hold what is in memory
        for before in ended:
            r = svc.call("GET", f"/tasks/{before['booking']['id']}")
            assert r.status_code == 200 and r.json() == before
        assert svc.store.fleet.by_request == {"r-2": "task-3", "r-3": "task-4"}
        again = svc.call("POST", "/tasks", "operator", json={"task": "Door",
                                                            "request_id": "r-0"})
        assert again.status_code == 200 and again.json() == ended[0]
        other = svc.call("POST", "/tasks", "operator", json={"symbol": "Door",
                                                            "request_id": "r-0"})
        assert error(other, 409)["message"].startswith(  # compared as read back from the log
            "request_id 'r-0' was used for task 'task-1' with another query")
        body = error(svc.call("POST", "/tasks/task-1/cancel", "operator"), 409)
        assert body["code"] == "conflict" and "completed" in body["message"]
        page = svc.call("GET", "/tasks", params={"after": "task-1", "limit": 1}).json()
        assert [t["booking"]["id"] for t in page] == ["task-3"]
    finally:
        svc.close()
    store = FleetStore(f"sqlite:///{tmp_path / 'fleet.db'}", clock=Clock(svc.clock.now + 5))
    store.open(model_files["paper"].read_bytes())
    try:  # after a restart the replayed fleet holds as little, and a retry still finds its task
        assert store.fleet.by_request == {"r-2": "task-3", "r-3": "task-4"}
        with TestClient(create_app(store, sweep_every=3600)) as http:
            again = http.post("/tasks", headers={"Authorization": f"Bearer {svc.admin}"},
                              json={"task": "Door", "request_id": "r-1"})
            other = http.post("/tasks", headers={"Authorization": f"Bearer {svc.admin}"},
                              json={"task": "Door", "priority": 5, "request_id": "r-1"})
        assert again.status_code == 200 and again.json() == ended[1]
        assert error(other, 409)["message"].startswith(
            "request_id 'r-1' was used for task 'task-2' with another priority")
    finally:
        store.close()


def test_queries_policies_and_the_task_list(service):
    service.online()
    made = [service.call("POST", "/tasks", json=body).json() for body in (
        {"symbol": "Stairs"}, {"requires": {"Arm": 1, "Aquatic": 1}, "policy": "coalition"},
        {"cue": ["Aquatic"], "priority": 3}, {"requires": ["Arm", "Aquatic"],
                                               "policy": "refuse"})]
    assert made[0]["query"] == {"symbol": "Stairs"}
    assert made[3]["status"] == "failed" and made[3]["missing"]
    listed = service.call("GET", "/tasks", params={"status": ["failed"]}).json()
    assert [t["booking"]["id"] for t in listed] == [made[3]["booking"]["id"]]
    ids = {t["booking"]["id"]: t["status"] for t in service.call("GET", "/tasks").json()}
    for group, keep in (("open", ("queued", "dispatched", "underway")),
                        ("done", ("completed", "failed", "canceled"))):
        grouped = service.call("GET", "/tasks", params={"status": group}).json()
        assert [t["booking"]["id"] for t in grouped] == [i for i, st in ids.items()
                                                         if st in keep]
    assert len(service.call("GET", "/tasks", params={"status": ["open", "failed"]}).json()) \
        == len(ids)
    page = service.call("GET", "/tasks", params={"limit": 2, "after": "task-1"}).json()
    assert [t["booking"]["id"] for t in page] == ["task-2", "task-3"]


def test_cancel_frees_the_robot_for_the_next_task(service):
    service.online("Robot #2")
    first = service.call("POST", "/tasks", json={"task": "Door"}).json()
    second = service.call("POST", "/tasks", json={"task": "Door"}).json()
    assert second["status"] == "queued"
    canceled = service.call("POST", f"/tasks/{first['booking']['id']}/cancel").json()
    assert canceled["status"] == "canceled"
    assert service.call("GET", "/tasks/task-2").json()["assigned_to"] == ["Robot #2"]
    again = service.call("POST", "/tasks/task-1/cancel")
    assert error(again, 409)["message"] == "task 'task-1' is canceled: it cannot cancel"


def test_a_silent_robot_goes_stale_on_the_sweep(tmp_path, model_files):
    svc = Service(f"sqlite:///{tmp_path / 'fleet.db'}", model_files["paper"],
                  heartbeat_timeout=5)
    try:
        svc.online()
        svc.call("POST", "/tasks", json={"task": "Door"})
        svc.clock.advance(4)
        svc.online("Robot #1", "Robot #3")  # heartbeats: no event, but fresh
        svc.clock.advance(2)
        swept = svc.store.sweep()
        assert [(e.type, e.robot) for e in swept][:2] == [("task_requeued", "Robot #2"),
                                                          ("robot_reported", "Robot #2")]
        r2 = svc.call("GET", "/robots/Robot #2").json()
        assert r2["status"] == "offline" and r2["stale"]
        assert r2["state"] == "stale"  # (taken offline for its silence: it reads so)
        assert svc.call("GET", "/tasks/task-1").json()["assigned_to"] == ["Robot #1"]
        states = {r["name"]: r["state"] for r in svc.call("GET", "/robots").json()}
        assert states == {"Robot #1": "working", "Robot #2": "stale", "Robot #3": "idle"}
        svc.call("PUT", "/robots/Robot #3/state", "Robot #3", json={"status": "offline"})
        svc.clock.advance(6)  # reported offline, then silent: offline, not also stale
        robots = {r["name"]: r for r in svc.call("GET", "/robots").json()}
        assert robots["Robot #3"]["stale"] and robots["Robot #3"]["state"] == "offline"
        svc.call("PUT", "/robots/Robot #2/state", "Robot #2", json={"status": "offline"})
        assert svc.call("GET", "/robots/Robot #2").json()["state"] == "offline"  # it says
    finally:
        svc.close()


# -- errors as data ------------------------------------------------------------------------
@pytest.mark.parametrize(("body", "status", "code", "loc"), [
    ({"task": "Nope"}, 422, "unknown_task", ["body", "task"]),
    ({"requires": ["Wings"]}, 422, "unknown_feature", ["body", "requires", 0]),
    ({"task": "Door", "symbol": "Door"}, 422, "invalid_query", ["body"]),
    ({}, 422, "invalid_query", ["body"]),
    ({"requires": 7}, 422, "wrong_type", ["body", "requires"]),
    ({"task": "Door", "colour": "red"}, 422, "unknown_field", ["body", "colour"]),
    ({"task": "Door", "priority": "high"}, 422, "wrong_type", ["body", "priority"]),
    ({"task": "Door", "priority": 10**7}, 422, "out_of_range", ["body", "priority"]),
    ({"task": "Door", "policy": "bid"}, 422, "invalid_choice", ["body", "policy"]),
    ({"requires": {"Arm": 2}}, 422, "out_of_range", ["body", "requires", "Arm"]),
])
def test_a_bad_task_is_one_error_with_a_code_and_a_place(service, body, status, code, loc):
    found = error(service.call("POST", "/tasks", json=body), status)
    assert found["code"] == code and found["loc"][:len(loc)] == loc, found
    assert service.store.events_after(0)[-1]["type"] != "task_submitted"


def test_malformed_bodies_paths_and_methods_are_errors_not_crashes(service):
    r = service.call("POST", "/tasks", content=b"{not json",
                     headers={"Content-Type": "application/json"})
    assert error(r, 422)["code"] == "malformed_request"
    assert error(service.call("GET", "/tasks/task-9"), 404)["code"] == "not_found"
    assert error(service.call("GET", "/robots/R9"), 404)["loc"] == ["robots", "R9"]
    assert error(service.call("GET", "/nowhere"), 404)["code"] == "not_found"
    assert error(service.call("DELETE", "/tasks"), 405)["code"] == "method_not_allowed"
    assert error(service.call("POST", "/robots", json={"name": "Robot #1",
                                                       "capabilities": ["Land"]}),
                 409)["code"] == "conflict"
    assert error(service.call("GET", "/tasks", params={"limit": 0}), 422)["code"] == \
        "out_of_range"
    assert error(service.call("GET", "/tasks", params={"after": "task-77"}), 404)
    # a query parameter it does not take, or one value given twice, is refused
    assert error(service.call("GET", "/tasks", params={"limt": 5}), 422) == {
        "code": "unknown_field", "loc": ["query", "limt"],
        "message": "a query parameter this endpoint does not take"}
    for path, twice in (("/tasks", [("limit", 1), ("limit", 2)]),
                        ("/events", [("follow", "false"), ("task", "a"), ("task", "b")])):
        body = error(service.call("GET", path, params=twice), 422)
        assert (body["code"], body["loc"]) == ("invalid_input", ["query", twice[-1][0]])
    both = service.call("GET", "/tasks", params=[("status", "queued"), ("status", "failed")])
    assert both.status_code == 200  # a list takes several


def test_names_in_paths_follow_the_name_rule_of_bodies(service):
    """A robot registered under one Unicode normalization is found, reported, tokened and
    removed under another, and with spaces around; a name the rule refuses is refused
    alike in a body and a path."""
    import unicodedata
    from urllib.parse import quote

    composed = "Caf\u00e9 #4"
    decomposed = unicodedata.normalize("NFD", composed)
    made = service.call("POST", "/robots", json={"name": decomposed, "capabilities": ["Arm"]})
    assert made.status_code == 201 and made.json()["name"] == composed
    service.tokens["cafe"] = service.store.create_token("robot", composed)
    for spelled in (composed, decomposed, f" {decomposed}  "):
        path = f"/robots/{quote(spelled, safe='')}"
        assert service.call("GET", path).json()["name"] == composed
        r = service.call("PUT", f"{path}/state", "cafe", json={"status": "idle"})
        assert r.status_code == 200 and r.json()["status"] == "idle"
    assert service.call("GET", "/tasks/%20task-9%20").json()["loc"] == ["tasks", "task-9"]
    for bad, char in (("Robot\u202e1", "U+202E RIGHT-TO-LEFT OVERRIDE"),
                      ("\ufeffRobot #1", "U+FEFF ZERO WIDTH NO-BREAK SPACE"),
                      ("Robot\u200b #1", "U+200B ZERO WIDTH SPACE"), ("Robot\t1", "U+0009")):
        body = error(service.call("POST", "/robots", json={"name": bad,
                                                           "capabilities": ["Arm"]}), 422)
        assert (body["code"], body["loc"]) == ("invalid_name", ["name"])
        assert char in body["message"] and bad not in body["message"]
        for method, path in (("GET", "/robots/{}"), ("DELETE", "/robots/{}"),
                             ("PUT", "/robots/{}/state")):
            found = error(service.call(method, path.format(quote(bad, safe="")),
                                       json={"status": "idle"}), 422)
            assert (found["code"], found["loc"]) == ("invalid_name", ["path", "name"])
            assert char in found["message"]
        found = error(service.call("POST", f"/tasks/{quote(bad, safe='')}/cancel"), 422)
        assert (found["code"], found["loc"]) == ("invalid_name", ["path", "task_id"])
    body = error(service.call("POST", "/tasks", json={"requires": ["Arm\u2066"]}), 422)
    assert (body["code"], body["loc"]) == ("invalid_name", ["body", "requires", 0])
    gone = service.call("DELETE", f"/robots/{quote(decomposed + ' ', safe='')}")
    assert gone.status_code == 204
    assert composed not in [r["name"] for r in service.call("GET", "/robots").json()]


@pytest.mark.parametrize(("path", "body", "loc"), [
    ("/tasks", b'{"task": "Door", "task": "PU"}', ["body", "task"]),
    ("/tasks", b'{"task": "Door", "location": {"x": 1, "y": 2, "x": 3}}',
     ["body", "location", "x"]),
    ("/tasks", b'{"requires": {"Arm": 1, "Arm": 0.5}}', ["body", "requires", "Arm"]),
    ("/tasks", b'{"task": "Door", "action": {"actionType": "pick", "actionParameters": '
               b'[{"key": "a", "value": 1}, {"key": "b", "value": 2, "key": "c"}]}}',
     ["body", "action", "actionParameters", 1, "key"]),
    ("/robots", b'{"name": "R9", "capabilities": ["Arm"], "name": "R10"}', ["body", "name"]),
    ("/robots/Robot%20%231/state", b'{"status": "idle", "status": "error"}',
     ["body", "status"]),
    ("/tasks/task-1/fail", b'{"reason": "a", "reason": "b"}', ["body", "reason"]),
    ("/planner", b'{"planner": "ranked", "planner": "greedy"}', ["body", "planner"]),
])
def test_a_key_given_twice_in_a_body_is_refused_at_the_key(service, path, body, loc):
    service.call("POST", "/tasks", json={"task": "Door"})  # task-1, for the fail
    before = service.store.events_after(0)
    method = "PUT" if path.endswith(("/state", "/planner")) else "POST"
    found = error(service.call(method, path, content=body,
                               headers={"Content-Type": "application/json"}), 422)
    assert (found["code"], found["loc"]) == ("duplicate_key", loc)
    assert f"'{loc[-1]}' is given more than once" in found["message"]
    assert service.store.events_after(0) == before  # nothing done


def test_every_route_that_reads_a_body_reads_it_strictly():
    import importlib
    import pkgutil

    from fastapi.routing import APIRoute

    from socm.service import routers
    from socm.service.bodies import JsonRoute

    modules = [importlib.import_module(f"{routers.__name__}.{info.name}")
               for info in pkgutil.iter_modules(routers.__path__)]
    routes = [r for m in modules for r in m.router.routes if isinstance(r, APIRoute)]
    with_body = [r.path for r in routes if r.body_field is not None]
    assert {"/tasks", "/robots", "/planner"} <= set(with_body)
    assert [r.path for r in routes if r.body_field is not None
            and not isinstance(r, JsonRoute)] == []


def test_bodies_past_the_bound_are_refused_with_413(service):
    big = json.dumps({"task": "Door", "labels": ["x" * 100] * 12_000}).encode()
    r = service.call("POST", "/tasks", content=big, headers={"Content-Type": "application/json"})
    assert error(r, 413)["code"] == "too_large"

    def chunks():  # no Content-Length: counted as it streams
        yield b'{"task": "Door", "labels": ['
        for _ in range(12_000):
            yield b'"' + b"x" * 100 + b'",'
        yield b'"x"]}'

    r = service.call("POST", "/tasks", content=chunks(),
                     headers={"Content-Type": "application/json"})
    assert error(r, 413)["code"] == "too_large"
    assert service.call("GET", "/tasks").json() == []


# -- the event log -------------------------------------------------------------------------
def test_the_event_stream_resumes_after_the_last_seq_seen(service):
    service.online()
    service.call("POST", "/tasks", json={"task": "Door"})
    sse = {"Accept": "text/event-stream"}
    streamed = service.call("GET", "/events", params={"follow": "false"}, headers=sse)
    messages = [m for m in streamed.text.split("\n\n") if m]
    seqs = [int(m.split("\n")[0].removeprefix("id: ")) for m in messages]
    assert seqs == sorted(set(seqs)) and len(seqs) == len(service.store.events_after(0))
    last = json.loads(messages[-1].split("data: ")[1])
    assert last["type"] == "task_dispatched" and last["seq"] == seqs[-1]
    # without asking for a stream (a plain curl): a JSON page, and the answer ends
    page = service.call("GET", "/events", params={"limit": 2})
    assert page.headers["content-type"] == "application/json"
    assert [e["seq"] for e in page.json()] == seqs[:2] == [1, 2]
    assert page.headers["X-Socm-Seq"] == "2"  # (the next page: after=2)
    rest = service.call("GET", "/events", params={"after": 2, "limit": 1000}).json()
    assert [e["seq"] for e in rest] == seqs[2:] and rest[-1] == last
    service.call("POST", "/tasks/task-1/cancel")
    resumed = service.call("GET", "/events", params={"follow": "false"},
                           headers={**sse, "Last-Event-ID": str(seqs[-1])})
    assert [json.loads(m.split("data: ")[1])["type"]
            for m in resumed.text.split("\n\n") if m] == ["task_canceled"]
    assert [e["type"] for e in service.call("GET", "/events", params={
        "after": seqs[-1]}).json()] == ["task_canceled"]


def test_what_a_dashboard_reads_who_the_map_and_one_task_s_history(service):
    service.online()
    assert service.call("GET", "/me", "operator").json() == {
        "name": "operator", "role": "operator", "robot": None}
    assert service.call("GET", "/me", "Robot #1").json()["robot"] == "Robot #1"
    answer = service.call("POST", "/model/allocate", "viewer",
                          json={"cue": ["Fast", "Aquatic"]}).json()
    assert answer["robot"] == "Robot #3" and len(answer["bmu"]) == 2
    assert [r["robot"] for r in answer["ranking"]][0] == "Robot #3"
    assert answer["candidates"][0]["task"] == "Float" and answer["recalled"]
    assert service.call("GET", "/tasks").json() == []  # asking dispatches nothing
    body = error(service.call("POST", "/model/allocate", json={"task": "Door",
                                                               "cue": ["Fast"]}), 422)
    assert body["loc"][0] == "body"
    service.call("POST", "/tasks", json={"task": "Door"})
    service.call("POST", "/tasks", json={"symbol": "Stairs"})
    robots = service.call("GET", "/robots")
    last = service.store.events_after(0)[-1]["seq"]
    assert robots.headers["X-Socm-Seq"] == str(last)
    assert service.call("GET", "/tasks").headers["X-Socm-Seq"] == str(last)
    history = service.call("GET", "/events", params={"task": "task-1"}).json()
    assert [e["type"] for e in history] == ["task_submitted", "task_dispatched"]
    assert {e["task"] for e in history} == {"task-1"}
    units = service.call("GET", "/model").json()["units"]
    assert all(u["robot_distance"] > 0 for u in units)


def test_the_dashboard_is_served_from_the_package_with_a_strict_policy(service):
    page = service.http.get("/")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert "default-src 'self'" in page.headers["content-security-policy"]
    assert '<script type="module" src="/dashboard/app.js">' in page.text
    for asset, kind in (("app.js", "javascript"), ("style.css", "text/css")):
        r = service.http.get(f"/dashboard/{asset}")
        assert r.status_code == 200 and kind in r.headers["content-type"]
    assert "http" not in service.http.get("/dashboard/style.css").text  # nothing from the web
    error(service.http.get("/dashboard/nothing.js"), 404)


def test_the_websocket_sends_the_same_events_after_a_token_message(service):
    service.online()
    with service.http.websocket_connect("/events?after=0") as ws:
        ws.send_json({"token": service.tokens["viewer"]})
        first = ws.receive_json()
    assert first["seq"] == 1 and first["type"] == "model_changed"
    with service.http.websocket_connect("/events") as ws:
        ws.send_json({"token": "socm_wrong"})
        assert ws.receive_json()["code"] == "unauthorized"


def test_a_websocket_with_a_strange_start_gets_an_error_not_a_crash(service):
    with service.http.websocket_connect(f"/events?after={10**30}") as ws:  # past any seq
        ws.send_json({"token": service.tokens["viewer"]})
        service.online("Robot #1")  # an event, after the bound: not sent, nothing breaks
    for frame in (b"\x00binary", "not json"):
        with service.http.websocket_connect("/events") as ws:
            if isinstance(frame, bytes):
                ws.send_bytes(frame)
            else:
                ws.send_text(frame)
            assert ws.receive_json()["code"] == "malformed_request"


def test_the_page_takes_any_query_and_its_files_carry_its_policy(service):
    assert service.http.get("/", params={"utm_source": "mail"}).status_code == 200
    copy = service.http.get("/dashboard/index.html")
    assert "default-src 'self'" in copy.headers["content-security-policy"]
    error(service.call("GET", "/robots", params={"utm_source": "mail"}), 422)  # the API does not


def test_asking_a_fleet_with_no_robots_is_a_conflict(service):
    for name in PAPER_ROBOTS:
        assert service.call("DELETE", f"/robots/{name}").status_code == 204
    body = error(service.call("POST", "/model/allocate", json={"cue": ["Fast"]}), 409)
    assert body["code"] == "conflict"


# -- the model -----------------------------------------------------------------------------
def test_get_model_draws_the_live_fleet(service):
    body = service.call("GET", "/model", "viewer").json()
    assert (body["rows"], body["cols"]) == (8, 8) and len(body["units"]) == 64
    assert body["robots"] == list(PAPER_ROBOTS) and body["task_bmus"]["Door"] == [3, 0]
    assert {u["robot"] for u in body["units"]} <= set(PAPER_ROBOTS)


def test_a_new_model_keeps_tasks_in_flight_and_a_bad_one_changes_nothing(service,
                                                                         model_files):
    service.online()
    door = service.call("POST", "/tasks", json={"task": "Door"}).json()
    put = {**service.as_("admin"), "Content-Type": "application/octet-stream"}
    bad = service.http.put("/model", content=b"PK\x03\x04 not a model", headers=put)
    assert error(bad, 422)["code"] == "invalid_model_file"
    other = service.http.put("/model", content=model_files["field"].read_bytes(), headers=put)
    assert error(other, 409)["message"].startswith("the new model's features differ")
    assert error(service.http.put("/model", content=b"x", headers={
        **service.as_("operator"), "Content-Type": "application/octet-stream"}), 403)
    new = service.http.put("/model", content=model_files["paper5"].read_bytes(), headers=put)
    assert new.status_code == 200 and new.json()["model_id"] == 2
    assert new.json()["params"]["random_state"] == 5
    kept = service.call("GET", f"/tasks/{door['booking']['id']}").json()
    assert kept["assigned_to"] == door["assigned_to"] and kept["status"] == "dispatched"


def test_a_crafted_model_upload_is_a_422_never_a_500(service, paper_file, tmp_path):
    with np.load(paper_file) as data:
        members = {k: data[k] for k in data.files}
    members["params"] = np.array("[" * 5000 + "]" * 5000)
    np.savez(tmp_path / "crafted.npz", **members)
    put = {**service.as_("admin"), "Content-Type": "application/octet-stream"}
    r = service.http.put("/model", content=(tmp_path / "crafted.npz").read_bytes(), headers=put)
    assert error(r, 422)["code"] == "too_deep"
    assert service.call("GET", "/model").json()["model_id"] == 1  # nothing changed


# -- restarts and the database -------------------------------------------------------------
def test_a_restart_replays_the_log_and_continues_its_seq(tmp_path, model_files):
    db = f"sqlite:///{tmp_path / 'fleet.db'}"
    first = Service(db, model_files["paper"])
    first.online()
    for body in ({"task": "Door"}, {"symbol": "Stairs"}, {"cue": ["Aquatic"]}):
        first.call("POST", "/tasks", json=body)
    first.call("POST", "/tasks/task-2/start", "Robot #1")
    before = first.call("GET", "/tasks").json(), first.call("GET", "/robots").json()
    last = first.store.events_after(0)[-1]["seq"]
    first.close()
    store = FleetStore(db, clock=Clock(first.clock.now + 5))
    assert store.open(model_files["paper"].read_bytes()) is None  # no second admin token
    second = TestClient(create_app(store, sweep_every=3600))
    headers = {"Authorization": f"Bearer {first.admin}"}
    after = (second.get("/tasks", headers=headers).json(),
             second.get("/robots", headers=headers).json())
    assert after[0] == before[0]
    assert [(r["name"], r["status"], r["task_id"]) for r in after[1]] == \
        [(r["name"], r["status"], r["task_id"]) for r in before[1]]
    second.post("/tasks", headers=headers, json={"task": "Door"})
    assert store.events_after(last)[0]["seq"] == last + 1
    store.close()


def test_a_checkpoint_lets_the_write_ahead_log_start_over_under_steady_writes(service):
    """Beside a stream of commits a checkpoint never catches up, and SQLite's log (which
    every read searches) would grow without end; the store's lets the next write start
    it over, so the log holds only what came since."""
    service.online("Robot #2")
    store, stop, writes = service.store, threading.Event(), []

    def robot_reporting():
        while not stop.is_set():  # a battery that changes: each report is a commit
            store.report("Robot #2", status="idle", battery=0.5 + 0.1 * (len(writes) % 2))
            writes.append(1)

    thread = threading.Thread(target=robot_reporting)
    thread.start()
    try:
        for _ in range(20):
            time.sleep(0.05)
            store.checkpoint()
    finally:
        stop.set()
        thread.join()
    with store.read_engine.connect() as conn:
        _, frames, _ = conn.exec_driver_sql("PRAGMA wal_checkpoint(PASSIVE)").one()
    assert len(writes) > 200 and frames < len(writes)  # each commit writes a frame or more


def test_the_migrations_build_the_tables_the_code_declares(tmp_path):
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    from socm.service.db import metadata

    engine = sa.create_engine(f"sqlite:///{tmp_path / 'm.db'}")
    with engine.begin() as conn:
        upgrade(conn)
        diff = compare_metadata(MigrationContext.configure(conn), metadata)
    assert diff == []
    engine.dispose()


def test_the_requests_migration_keeps_the_request_ids_already_logged(tmp_path):
    from socm.service import db as tables

    engine = sa.create_engine(f"sqlite:///{tmp_path / 'm.db'}")
    with engine.begin() as conn:
        upgrade(conn, "0001")
        conn.execute(tables.events.insert(), [
            {"type": "task_submitted", "time": 1.0, "task": "task-1", "reason": "submitted",
             "data": {"number": 1, "request_id": "r-1"}},
            {"type": "task_submitted", "time": 2.0, "task": "task-2", "reason": "submitted",
             "data": {"number": 2, "request_id": None}},
            {"type": "task_submitted", "time": 2.5, "task": "task-3", "reason": "submitted",
             "data": {"number": 3, "request_id": "r-1"}},  # no fleet logs this: the first wins
            {"type": "task_completed", "time": 3.0, "task": "task-1", "reason": "done",
             "data": {}}])
        upgrade(conn)
        assert conn.execute(sa.select(tables.requests)).all() == [
            (tables.request_key("r-1"), "task-1")]
    engine.dispose()


# -- the planner ---------------------------------------------------------------------------
def test_the_planner_is_read_by_anyone_and_changed_by_an_admin_for_every_process(
        tmp_path, model_files):
    db = f"sqlite:///{tmp_path / 'fleet.db'}"
    svc = Service(db, model_files["paper"])
    assert svc.call("GET", "/planner", "viewer").json() == {
        "planner": "ranked", "planners": ["ranked", "socm", "greedy", "ssi", "cbba"]}
    assert error(svc.call("PUT", "/planner", "operator", json={"planner": "socm"}),
                 403)["code"] == "forbidden"
    bad = error(svc.call("PUT", "/planner", json={"planner": "milp"}), 422)
    assert bad["code"] == "invalid_choice" and "static instances" in bad["message"]
    assert error(svc.call("PUT", "/planner", json={"planner": "auction"}), 422)["code"] == \
        "invalid_choice"
    assert error(svc.call("PUT", "/planner", json={}), 422)["code"] == "missing_field"
    # tasks queued before the switch are the new planner's too
    svc.online("Robot #1")
    svc.call("POST", "/tasks", json={"task": "Door"})  # Robot #1 takes it
    waiting = svc.call("POST", "/tasks", json={"requires": ["Fast"]}).json()
    assert waiting["status"] == "queued"
    assert svc.call("PUT", "/planner", json={"planner": "socm"}).json()["planner"] == "socm"
    changed = [e for e in svc.store.events_after(0) if e["type"] == "planner_changed"]
    assert [(e["data"], e["reason"]) for e in changed] == [({"planner": "socm"},
                                                           "planner socm by admin")]
    svc.online("Robot #3")
    assert svc.call("GET", f"/tasks/{waiting['booking']['id']}").json()["assigned_to"] == \
        ["Robot #3"]
    svc.close()
    store = FleetStore(db, clock=Clock(svc.clock.now + 1))  # another process, or a restart
    store.open()
    assert store.fleet.planner_name == "socm"
    store.close()


def test_a_task_s_place_and_duration_reach_the_planner_and_come_back(service):
    service.online()
    service.call("PUT", "/planner", json={"planner": "greedy"})
    for name, xy in (("Robot #1", (0, 0)), ("Robot #2", (90, 0)), ("Robot #3", (0, 90))):
        r = service.call("PUT", f"/robots/{name}/state", name,
                         json={"status": "idle", "location": {"x": xy[0], "y": xy[1]}})
        assert r.status_code == 200
    # Fast is Robot #1's and Robot #3's: greedy sends the nearer, Robot #3 (10 m away)
    task = service.call("POST", "/tasks", json={"requires": ["Fast"], "duration": 60,
                                                "location": {"x": 0, "y": 80}}).json()
    assert task["assigned_to"] == ["Robot #3"] and task["duration"] == 60.0
    assert task["location"] == {"x": 0.0, "y": 80.0}
    now = service.clock.now
    assert task["eta"] == {"Robot #3": round((now + 10.0) * 1000)}  # 10 m at 1 m/s
    bad = error(service.call("POST", "/tasks", json={"task": "Door", "duration": -1}), 422)
    assert bad["loc"] == ["body", "duration"]


# -- settings ------------------------------------------------------------------------------
def test_a_process_started_by_hand_is_configured_by_socm_variables(tmp_path, model_files,
                                                                    monkeypatch, capsys):
    from socm.service.run import app_from_env

    monkeypatch.setenv("SOCM_DB", f"sqlite:///{tmp_path / 'fleet.db'}")
    monkeypatch.setenv("SOCM_MODEL", str(model_files["paper"]))
    monkeypatch.setenv("SOCM_HEARTBEAT_TIMEOUT", "12.5")
    app = app_from_env()  # a new database: seeded with SOCM_MODEL, its admin token said
    token = capsys.readouterr().out.split()[-1]
    with TestClient(app) as http:
        robots = http.get("/robots", headers={"Authorization": f"Bearer {token}"}).json()
    assert [r["name"] for r in robots] == list(PAPER_ROBOTS)
    assert app.state.store.heartbeat_timeout == 12.5
    app.state.store.close()


@pytest.mark.parametrize(("env", "loc", "code"), [
    ({}, "SOCM_DB", "missing_field"),
    ({"SOCM_DB": "sqlite:///x.db", "SOCM_PORT": "http"}, "SOCM_PORT", "wrong_type"),
    ({"SOCM_DB": "sqlite:///x.db", "SOCM_HEARTBEAT_TIMEOUT": "0"}, "SOCM_HEARTBEAT_TIMEOUT",
     "out_of_range"),
    ({"SOCM_DB": "sqlite:///x.db", "SOCM_PLANNER": "milp"}, "SOCM_PLANNER", "invalid_choice"),
    ({"SOCM_DB": "sqlite:///x.db", "SOCM_SPEED": "-1"}, "SOCM_SPEED", "out_of_range"),
])
def test_a_missing_or_bad_setting_is_one_error_naming_its_variable(env, loc, code,
                                                                   monkeypatch):
    from socm.service.settings import Settings

    monkeypatch.delenv("SOCM_DB", raising=False)
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    with pytest.raises(socm.InputError) as info:
        Settings.load()
    assert (info.value.code, info.value.loc) == (code, (loc,))


def test_settings_pass_to_a_worker_through_the_environment_whole(tmp_path, monkeypatch):
    from socm.service.settings import Settings

    given = Settings.load(db="sqlite:///x.db", model=tmp_path / "m.npz", port=9000,
                          heartbeat_timeout=2.5, workers=3)
    for name, value in given.environ().items():
        if value is not None:  # unset: the default (as socm serve leaves it for its workers)
            monkeypatch.setenv(name, value)
    assert Settings.load() == given
    # the options win over the variables; a setting given neither has its default
    assert Settings.load(db="sqlite:///y.db", port=9001).model_dump() == {
        **given.model_dump(), "db": "sqlite:///y.db", "port": 9001}
    monkeypatch.delenv("SOCM_WORKERS")
    assert Settings.load().workers == 1
