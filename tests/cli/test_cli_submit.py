"""``socm task submit`` retried: a request id by default, printed, reused by the client's
own retry of a timeout and by ``--request-id`` (against a stand-in for the service)."""

from __future__ import annotations

import json

import httpx
import pytest
from cli_helpers import error_line, run

import socm.client
from socm.client import FleetClient

# a queued task as the service answers it (the client checks every answer's shape)
TASK = {"booking": {"id": "task-1", "request_id": None, "unix_millis_request_time": 0,
                    "unix_millis_earliest_start_time": None, "priority": 0, "labels": [],
                    "requester": "admin"},
        "query": {"task": "Door"}, "policy": "allocate", "status": "queued",
        "assigned_to": [], "coverage": None, "missing": [], "ranking": [], "location": None,
        "duration": None, "action": None, "eta": {}, "unix_millis_start_time": None,
        "unix_millis_finish_time": None, "reason": "queued"}


class Service:
    """Answers ``POST /tasks`` as the service does, after dropping the first ``drop``
    answers (the task is made, the answer lost: the issue's timeout)."""

    def __init__(self, drop: int = 0):
        self.drop = drop
        self.bodies: list[dict] = []
        self.made: dict[str, dict] = {}

    def __call__(self, request: httpx.Request) -> httpx.Response:
        body = json.loads(request.content)
        self.bodies.append(body)
        rid = body["request_id"]
        status = 200 if rid in self.made else 201
        self.made.setdefault(rid, {**TASK, "booking": {
            **TASK["booking"], "id": f"task-{len(self.made) + 1}", "request_id": rid}})
        if self.drop:
            self.drop -= 1
            raise httpx.ReadTimeout("timed out", request=request)
        return httpx.Response(status, json=self.made[rid])


@pytest.fixture
def service(monkeypatch):
    def serve(drop: int = 0) -> Service:
        fake = Service(drop)
        monkeypatch.setattr("socm.cli.service._client", lambda url, token: FleetClient(
            url, token, transport=httpx.MockTransport(fake)))
        return fake
    monkeypatch.setattr(socm.client, "RETRY_DELAY", 0.0)
    return serve


def test_a_submission_carries_a_new_request_id_and_prints_it(service, capsys):
    fake = service()
    for _ in range(2):
        code, out, _ = run(capsys, "task", "submit", "Door")
        assert code == 0
    first, second = (b["request_id"] for b in fake.bodies)
    assert first != second and len(first) >= 32  # a new id each time: two tasks
    assert out == f"task-2: queued, nobody yet\n  request_id: {second}\n"


def test_a_timed_out_submission_is_retried_with_its_id_and_books_once(service, capsys):
    fake = service(drop=1)
    code, out, _ = run(capsys, "task", "submit", "Door", "--json")
    assert code == 0 and len(fake.bodies) == 2
    assert fake.bodies[0] == fake.bodies[1]  # the same body, the same id
    assert len(fake.made) == 1 and json.loads(out)["booking"]["id"] == "task-1"


def test_no_answer_at_all_names_the_id_to_retry_with(service, capsys):
    fake = service(drop=3)  # every attempt (1 and 2 retries) times out
    code, out, err = run(capsys, "task", "submit", "Door", "--url", "http://fleet:1")
    rid = fake.bodies[0]["request_id"]
    assert (code, out, len(fake.bodies)) == (2, "", 3)
    assert {b["request_id"] for b in fake.bodies} == {rid}
    assert error_line(err) == (
        "socm: error: --url: no answer from http://fleet:1 (ReadTimeout: timed out, 3 "
        "attempts); the task may have been made: to retry safely, submit again with "
        f"--request-id {rid}")
    # as told: the same id again is the task the lost answers held, not a second one
    fake.drop = 0
    code, out, _ = run(capsys, "task", "submit", "Door", "--request-id", rid)
    assert code == 0 and out.startswith("task-1: queued") and len(fake.made) == 1
    assert fake.bodies[-1]["request_id"] == rid


def test_the_client_sends_an_id_and_retries_only_submissions(monkeypatch):
    monkeypatch.setattr(socm.client, "RETRY_DELAY", 0.0)
    fake = Service(drop=2)
    with FleetClient("http://fleet", None, transport=httpx.MockTransport(fake)) as client:
        task = client.submit_task(task="Door")
    assert len(fake.bodies) == 3 and len(fake.made) == 1
    assert task["booking"]["request_id"] == fake.bodies[0]["request_id"]
    with FleetClient("http://fleet", None, retries=0,
                     transport=httpx.MockTransport(Service(drop=1))) as client, \
            pytest.raises(socm.client.ServiceError) as info:
        client.submit_task(task="Door", request_id="mine")
    assert info.value.code == "unreachable"

    def down(request: httpx.Request) -> httpx.Response:
        calls.append(request)
        raise httpx.ConnectError("refused", request=request)

    calls: list[httpx.Request] = []
    with FleetClient("http://fleet", None, transport=httpx.MockTransport(down)) as client, \
            pytest.raises(socm.client.ServiceError):
        client.get_task("task-1")  # a read is not retried: one call
    assert len(calls) == 1
