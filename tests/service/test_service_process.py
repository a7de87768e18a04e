"""The real service in subprocesses: killed with SIGKILL under load it loses nothing it
acknowledged; after a restart silent robots go stale; several processes on one
PostgreSQL database never dispatch a robot twice; the fleet commands over HTTP."""

from __future__ import annotations

import itertools
import json
import random
import signal
import subprocess
import sys
import threading
import time

import httpx
import pytest
from cli_helpers import run
from service_helpers import PAPER_ROBOTS, Clock, Server, check_no_double_dispatch

from socm.client import FleetClient, ServiceError

pytestmark = pytest.mark.slow  # every test starts socm serve in a subprocess

TASKS = ["Door", "PU", "PD", "Fire-D", "Stairs", "R-S", "PTR", "PTW", "Float", "Fire-ex"]


def quoted(name: str) -> str:
    return name.replace("#", "%23")


class Load:
    """Submitters (each request with a request_id, acknowledged ones recorded) and a
    robot side that starts and completes what it is given and drops a robot now and
    then, across one or more service URLs."""

    def __init__(self, urls: list[str], token: str, submitters: int = 4, seed: int = 0):
        self.urls, self.token = urls, token
        self.acked: dict[str, dict] = {}
        self.stop = threading.Event()
        self.threads = [threading.Thread(target=self._submit, args=(k, seed + k))
                        for k in range(submitters)]
        self.threads.append(threading.Thread(target=self._robots, args=(seed,)))
        self.errors: list[str] = []

    def client(self, i: int) -> httpx.Client:
        return httpx.Client(base_url=self.urls[i % len(self.urls)], timeout=10,
                            headers={"Authorization": f"Bearer {self.token}"})

    def __enter__(self) -> Load:
        for t in self.threads:
            t.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=30)

    def _submit(self, k: int, seed: int) -> None:
        rng = random.Random(seed)
        with self.client(k) as http:
            i = 0
            while not self.stop.is_set():
                rid = f"w{k}-{i}"
                i += 1
                try:
                    r = http.post("/tasks", json={"task": rng.choice(TASKS), "request_id": rid,
                                                  "priority": rng.randrange(3)})
                except httpx.TransportError:
                    return  # the service is gone: what it acknowledged is in acked
                if r.status_code in (200, 201):
                    self.acked[rid] = r.json()
                else:
                    self.errors.append(r.text)

    def _robots(self, seed: int) -> None:
        rng = random.Random(seed)
        with self.client(seed + 1) as http:
            while not self.stop.is_set():
                try:
                    for t in http.get("/tasks", params={"status": ["dispatched", "underway"],
                                                        "limit": 50}).json():
                        verb = "start" if t["status"] == "dispatched" else "complete"
                        http.post(f"/tasks/{t['booking']['id']}/{verb}")
                    name = quoted(rng.choice(PAPER_ROBOTS))
                    status = "offline" if rng.random() < 0.2 else "idle"
                    http.put(f"/robots/{name}/state", json={"status": status})
                except (httpx.TransportError, ValueError):
                    return


def online(url: str, token: str, names=PAPER_ROBOTS) -> None:
    with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {token}"}) as http:
        for name in names:
            assert http.put(f"/robots/{quoted(name)}/state",
                            json={"status": "idle"}).status_code == 200


def all_events(url: str, token: str) -> list[dict]:
    with FleetClient(url, token) as client:
        return list(client.events(0))


def test_sigkill_under_load_loses_nothing_acknowledged(tmp_path, paper_file):
    db = f"sqlite:///{tmp_path / 'fleet.db'}"
    server = Server(paper_file, db, tmp_path).start()
    token = server.token
    online(server.url, token)
    with Load([server.url], token) as load:
        time.sleep(1.5)
        server.kill(signal.SIGKILL)  # mid-load: requests are in flight
    assert len(load.acked) > 20 and not load.errors, load.errors[:3]
    again = Server(paper_file, db, tmp_path).start()
    try:
        assert again.token is None  # the database had its admin token
        http = httpx.Client(base_url=again.url, headers={"Authorization": f"Bearer {token}"})
        order = {"queued": 0, "dispatched": 1, "underway": 2}
        for rid, seen in load.acked.items():
            task_id = seen["booking"]["id"]
            now = http.get(f"/tasks/{task_id}").json()
            assert now["booking"]["request_id"] == rid and now["query"] == seen["query"]
            if seen["status"] in order and now["status"] in order:
                # it may have been requeued since, never un-started without a reason
                assert now["status"] != "queued" or "robot" in now["reason"] or \
                    seen["status"] == "queued"
            elif seen["status"] not in order:
                assert now["status"] == seen["status"]  # ended stays ended
            # the same request again (the same body): its task, nothing new
            retry = http.post("/tasks", json={**seen["query"], "request_id": rid,
                                              "priority": seen["booking"]["priority"]})
            assert retry.status_code == 200 and retry.json()["booking"]["id"] == task_id
        events = all_events(again.url, token)
        status = check_no_double_dispatch(events)
        tasks, page = {}, [None]
        while page:  # the list, a page at a time (it holds open tasks and recent ended)
            after = {"after": page[-1]["booking"]["id"]} if page[-1] else {}
            page = http.get("/tasks", params={"limit": 1000, **after}).json()
            tasks.update((t["booking"]["id"], t) for t in page)
        for task_id in set(status) - set(tasks):  # the rest by id
            tasks[task_id] = http.get(f"/tasks/{task_id}").json()
        assert {k: t["status"] for k, t in tasks.items()} == status
        robots = http.get("/robots").json()
        held = [r["task_id"] for r in robots if r["task_id"] is not None]
        assert len(held) == len(set(held)) or all(
            len(tasks[t]["assigned_to"]) > 1 for t in held)
        http.close()
    finally:
        again.kill(signal.SIGTERM)


def test_after_a_restart_robots_that_stay_silent_go_stale(tmp_path, paper_file):
    db = f"sqlite:///{tmp_path / 'fleet.db'}"
    server = Server(paper_file, db, tmp_path, "--heartbeat-timeout", "1.5").start()
    token = server.token
    online(server.url, token, ["Robot #2"])
    with FleetClient(server.url, token) as client:
        door = client.submit_task(task="Door")
    assert door["assigned_to"] == ["Robot #2"]
    server.kill(signal.SIGKILL)
    again = Server(paper_file, db, tmp_path, "--heartbeat-timeout", "1.5").start()
    try:
        online(again.url, token, ["Robot #1"])
        deadline = time.monotonic() + 10
        with FleetClient(again.url, token) as client:
            while time.monotonic() < deadline:
                client.report_state("Robot #1", "idle")  # keeps reporting: stays fresh
                task = client.get_task(door["booking"]["id"])
                if task["assigned_to"] == ["Robot #1"]:
                    break
                time.sleep(0.2)
            assert task["assigned_to"] == ["Robot #1"]
            assert client.get_robot("Robot #2")["status"] == "offline"
            reasons = [e["reason"] for e in client.events(0) if e["type"] == "task_requeued"]
            assert reasons == ["robot 'Robot #2' is stale (no report for 1.5 s)"]
    finally:
        again.kill(signal.SIGTERM)


def test_the_fleet_commands_over_a_running_service(tmp_path, paper_file, monkeypatch,
                                                     capsys):
    db = f"sqlite:///{tmp_path / 'fleet.db'}"
    server = Server(paper_file, db, tmp_path).start()
    try:
        monkeypatch.setenv("SOCM_URL", server.url)
        monkeypatch.setenv("SOCM_TOKEN", server.token)
        code, out, err = run(capsys, "token", "create", "--db", db, "--role", "operator",
                              "--name", "ops")
        assert code == 0 and out.strip().splitlines()[-1].startswith("socm_")
        operator = out.strip().splitlines()[-1]
        for name in PAPER_ROBOTS[:2]:
            assert run(capsys, "robot", "report", name, "--status", "idle")[0] == 0
        code, out, _ = run(capsys, "robot", "report", "Robot #3", "--status", "idle",
                           "--battery", "0.5")
        rows = [line for line in out.splitlines() if "Robot #3" in line]
        assert code == 0 and len(rows) == 1 and "idle" in rows[0] and "50%" in rows[0]
        code, out, _ = run(capsys, "robot", "show", "Robot #3", "--json")
        assert code == 0 and json.loads(out)["battery"] == 0.5
        code, out, _ = run(capsys, "task", "submit", "Door", "--token", operator)
        *lines, rid = out.splitlines()
        assert (code, lines) == (0, ["task-1: dispatched, Robot #2 (coverage 0.71)",
                                     "  missing: Infrared, Pan-tilt"])
        assert rid.startswith("  request_id: ")  # a retry with it books nothing more
        code, again, _ = run(capsys, "task", "submit", "Door", "--request-id", rid[14:])
        assert code == 0 and again == out
        code, out, _ = run(capsys, "task", "submit", "--cue", "Aquatic", "--json")
        cued = json.loads(out)
        assert code == 0 and cued["query"] == {"cue": {"Aquatic": 1.0}}
        ranked = [r["robot"] for r in cued["ranking"] if r["robot"] != "Robot #2"]
        assert cued["assigned_to"] == ranked[:1]  # the best free robot (#2 has Door)
        assert run(capsys, "robot", "report", "Robot #2", "--status", "offline")[0] == 0
        code, out, _ = run(capsys, "task", "show", "task-1")
        assert out.startswith("task-1: dispatched, Robot #3")  # #1 has the cued task
        code, out, _ = run(capsys, "task", "list", "--status", "dispatched")
        assert code == 0 and "task-1" in out and "task-2" in out
        code, out, _ = run(capsys, "events", "--after", "0")
        assert '"reason": "robot \'Robot #2\' is offline"' in out
        code, out, _ = run(capsys, "task", "cancel", "task-1")
        assert out.startswith("task-1: canceled")
        code, _, err = run(capsys, "task", "cancel", "task-1")
        assert code == 2 and err == "socm: error: tasks.task-1: task 'task-1' is canceled: " \
                                    "it cannot cancel\n"
        code, _, err = run(capsys, "task", "submit", "Door", "--token", "socm_bad")
        assert code == 2 and "the token is not known" in err
        code, out, _ = run(capsys, "robot", "list")
        assert code == 0 and "Robot #2" in out and "offline" in out
    finally:
        server.kill(signal.SIGTERM)
    code, _, err = run(capsys, "task", "list", "--url", server.url)
    assert code == 2 and err.startswith(f"socm: error: --url: no answer from {server.url}")


# -- PostgreSQL: several processes on one database -----------------------------------------
@pytest.mark.postgres
def test_two_processes_on_postgresql_never_dispatch_a_robot_twice(tmp_path, paper_file,
                                                                  postgres):
    pg, url = postgres
    first = Server(paper_file, url, tmp_path).start()
    second = Server(paper_file, url, tmp_path).start()
    try:
        assert first.token is not None and second.token is None
        token = first.token
        online(second.url, token)
        with Load([first.url, second.url], token, submitters=6, seed=7) as load:
            time.sleep(3)
        assert len(load.acked) > 50 and not load.errors, load.errors[:3]
        # both processes see one fleet: the same log, the same tasks
        events = all_events(first.url, token)
        assert events == all_events(second.url, token)
        status = check_no_double_dispatch(events)
        assert sum(s == "completed" for s in status.values()) > 5
        ids = {t["booking"]["id"] for t in load.acked.values()}
        assert ids <= set(status)
    finally:
        first.kill(signal.SIGTERM)
        second.kill(signal.SIGTERM)


@pytest.mark.postgres
def test_serve_with_two_workers_on_postgresql(tmp_path, paper_file, postgres):
    pg, _ = postgres
    server = Server(paper_file, pg.database("workers"), tmp_path, "--workers", "2",
                    "--planner", "socm").start()
    try:
        for _ in range(6):  # whichever worker answers runs the planner asked for
            r = httpx.get(f"{server.url}/planner",
                          headers={"Authorization": f"Bearer {server.token}"})
            assert r.json()["planner"] == "socm"
        online(server.url, server.token)
        with Load([server.url], server.token, submitters=4, seed=3) as load:
            time.sleep(2)
        assert len(load.acked) > 20 and not load.errors
        check_no_double_dispatch(all_events(server.url, server.token))
    finally:
        server.kill(signal.SIGTERM)


def test_serve_refuses_a_planner_of_static_instances_in_one_line(tmp_path, paper_file):
    done = subprocess.run([sys.executable, "-m", "socm", "serve", str(paper_file), "--db",
                           f"sqlite:///{tmp_path / 'fleet.db'}", "--planner", "milp"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.startswith("socm: error: --planner: the milp planner plans static")
    assert len(done.stderr.splitlines()) == 1 and not (tmp_path / "fleet.db").exists()


@pytest.mark.postgres
def test_any_request_id_finds_its_task_late_on_postgresql(paper_file, postgres, monkeypatch):
    """PostgreSQL's text takes no NUL: the requests table keys ids by their hash, so any
    id a client may send is kept, and a retry after its task left memory finds it."""
    from fastapi.testclient import TestClient

    from socm.service import FleetStore, create_app

    pg, _ = postgres
    monkeypatch.setattr("socm.service.store.KEEP_FINISHED", 1)
    store = FleetStore(pg.database("requests"), clock=Clock())
    admin = {"Authorization": f"Bearer {store.open(paper_file.read_bytes())}"}
    ids = ["a\x00b", "\u00e9" * 200, "r-1"]
    try:
        with TestClient(create_app(store, sweep_every=3600)) as http:
            made = []
            for rid in ids:
                r = http.post("/tasks", headers=admin, json={"task": "Door", "request_id": rid})
                assert r.status_code == 201, r.text
                made.append(http.post(f"/tasks/{r.json()['booking']['id']}/cancel",
                                      headers=admin).json())
            assert len(store.fleet.by_request) == 1  # the last ended task's, no more
            for rid, before in zip(ids, made, strict=True):
                again = http.post("/tasks", headers=admin,
                                  json={"task": "Door", "request_id": rid})
                assert again.status_code == 200 and again.json() == before
    finally:
        store.close()


@pytest.mark.postgres
def test_failover_a_client_of_two_processes_loses_nothing_when_one_is_killed(
        tmp_path, paper_file, postgres):
    """Two processes on one PostgreSQL database; clients of both (``FleetClient(urls=)``)
    under load; one is killed with SIGKILL: the clients go on with the other (the same
    request ids again), nothing acknowledged is lost, no robot is booked twice, and the
    survivor answers within 2 s of the kill."""
    pg, _ = postgres
    url = pg.database("failover")
    first = Server(paper_file, url, tmp_path).start()
    second = Server(paper_file, url, tmp_path).start()
    token = first.token
    urls = [first.url, second.url]
    online(second.url, token)
    acked: dict[str, str] = {}  # request id -> task id
    answered: list[float] = []  # when each acknowledgement came
    errors: list[str] = []
    stop = threading.Event()

    def submitter(k: int) -> None:
        rng = random.Random(k)
        with FleetClient(urls=urls, token=token, timeout=5) as client:
            for i in itertools.count():
                if stop.is_set():
                    return
                rid = f"f{k}-{i}"
                try:
                    task = client.submit_task(task=rng.choice(TASKS), request_id=rid)
                except ServiceError as exc:
                    errors.append(f"{rid}: {exc}")
                    return
                acked[rid] = task["booking"]["id"]
                answered.append(time.monotonic())

    def robots() -> None:
        with FleetClient(urls=list(reversed(urls)), token=token, timeout=5) as client:
            while not stop.is_set():
                try:
                    for t in client.list_tasks(status=["dispatched", "underway"]):
                        if t["status"] == "dispatched":
                            client.start_task(t["booking"]["id"])
                        else:
                            client.complete_task(t["booking"]["id"])
                except ServiceError:  # (a call cut by the kill, or a task moved on)
                    time.sleep(0.05)

    threads = [threading.Thread(target=submitter, args=(k,)) for k in range(3)]
    threads.append(threading.Thread(target=robots))
    try:
        for t in threads:
            t.start()
        time.sleep(2.0)
        before = len(acked)
        killed = time.monotonic()
        first.kill(signal.SIGKILL)
        time.sleep(2.5)
        stop.set()
        for t in threads:
            t.join(timeout=30)
        assert not errors, errors[:3]
        assert before > 20 and len(acked) > before + 20
        assert min(t for t in answered if t > killed) - killed < 2.0
        with FleetClient(second.url, token) as client:
            for rid, task_id in acked.items():  # each acknowledged task is there
                assert client.get_task(task_id)["booking"]["request_id"] == rid
            events = list(client.events(0))
        tasks = {e["task"] for e in events if e["type"] == "task_submitted"}
        assert set(acked.values()) <= tasks
        submitted = [e["data"]["request_id"] for e in events if e["type"] == "task_submitted"]
        assert len(submitted) == len(set(submitted))  # no request made two tasks
        check_no_double_dispatch(events)
    finally:
        stop.set()
        first.kill(signal.SIGKILL)
        second.kill(signal.SIGTERM)
