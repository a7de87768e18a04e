"""socm serve as the VDA 5050 master control of real, independent vehicles: a real
Mosquitto, virtual AGVs from npm's vda-5050-lib (each in a process of its own), tasks
submitted over HTTP and finished by the vehicles' own action states."""

from __future__ import annotations

import contextlib
import time
from urllib.parse import quote

import httpx
import pytest
from service_helpers import Server
from service_helpers import until as wait_until

import socm

pytestmark = [pytest.mark.mqtt, pytest.mark.slow]

PAPER = {"Robot #1": ("r1", 0.0), "Robot #2": ("r2", 2.0), "Robot #3": ("r3", 4.0)}
WORK = {"actionType": "work", "actionScopes": ["node"]}


@pytest.fixture
def model_file(tmp_path):
    """The paper's model, its three robots bound to vehicles socm/r1..r3."""
    data = socm.Scenario.model_validate(socm.load_scenario("paper").to_data())
    robots = [{"name": r.name, "capabilities": r.capabilities,
               "vda": {"manufacturer": "socm", "serialNumber": PAPER[r.name][0]}}
              for r in data.robots]
    scenario = data.with_robots(robots)
    path = tmp_path / "paper-vda.npz"
    socm.SOCM(random_state=0).fit(scenario).save(path)
    return path


def serve(model_file, tmp_path, mosquitto, *args):
    server = Server(model_file, f"sqlite:///{tmp_path / 'fleet.db'}", tmp_path,
                    "--mqtt", mosquitto.url, "--heartbeat-timeout", "60", *args).start()
    http = httpx.Client(base_url=server.url, timeout=10,
                        headers={"Authorization": f"Bearer {server.token}"})
    return server, http


@contextlib.contextmanager
def serving(model_file, tmp_path, mosquitto, *args):
    """:func:`serve`'s client, the server killed and the client closed on leaving."""
    server, http = serve(model_file, tmp_path, mosquitto, *args)
    try:
        yield http
    finally:
        http.close()
        server.kill()


def vehicles(start_agvs, agv, names=PAPER, **extra):
    """Each robot's vehicle, in a process of its own (so one can be killed alone)."""
    out = {}
    for name in names:
        serial, x = PAPER[name]
        options = {"speed": 4.0, "actions": [WORK], **extra.get(name, {})}
        out[name] = start_agvs([agv(serial, x, 0.0, **options)])
    return out


def until(what, check, timeout=30.0, http=None):
    seen = None if http is None else (lambda: f"robots: {http.get('/robots').json()}"
                                      f"\nvda: {http.get('/vda').json()}")
    return wait_until(what, check, timeout, seen)


def work_for(seconds):
    """The vehicles' ``work`` action, running ``seconds``."""
    return {"actionType": "work", "actionParameters": [{"key": "durationSeconds",
                                                        "value": seconds}]}


def robots_idle(http, names):
    robots = {r["name"]: r for r in http.get("/robots").json()}
    return all(robots[n]["status"] == "idle" and robots[n]["actions"] for n in names)


def task(http, task_id):
    return http.get(f"/tasks/{task_id}").json()


def test_the_paper_robots_as_vehicles_do_door_pu_and_fire_d(model_file, tmp_path, mosquitto,
                                                           start_agvs, agv):
    with serving(model_file, tmp_path, mosquitto) as http:
        vehicles(start_agvs, agv)
        until("the vehicles reported and listed their actions",
              lambda: robots_idle(http, PAPER), http=http)
        robots = {r["name"]: r for r in http.get("/robots").json()}
        assert robots["Robot #2"]["vda"] == {"manufacturer": "socm", "serialNumber": "r2"}
        assert robots["Robot #2"]["location"] == {"x": 2.0, "y": 0.0}
        assert "work" in robots["Robot #2"]["actions"] and "noop" in robots["Robot #2"]["actions"]
        ids = {}
        for name, (x, y) in (("Door", (2.0, 6.0)), ("PU", (8.0, 0.0)), ("Fire-D", (4.0, -6.0))):
            r = http.post("/tasks", json={"task": name, "location": {"x": x, "y": y}})
            assert r.status_code == 201, r.text
            ids[name] = r.json()["booking"]["id"]
        done = {name: until(f"{name} completed", lambda i=i: (
            t := task(http, i))["status"] == "completed" and t) for name, i in ids.items()}
        assert done["Door"]["assigned_to"] == ["Robot #2"]  # the paper's answer
        last = {}
        for name, t in sorted(done.items(), key=lambda d: d[1]["unix_millis_finish_time"]):
            serial = PAPER[t["assigned_to"][0]][0]
            assert t["reason"] == f"completed by vehicle socm/{serial}", name
            last[t["assigned_to"][0]] = t
        # the vehicles drove there: each robot is where its last task was
        robots = {r["name"]: r for r in http.get("/robots").json()}
        for robot, t in last.items():
            assert robots[robot]["location"] == t["location"] and robots[robot]["status"] == \
                "idle"
        state = http.get("/vda").json()
        assert state["session"] == "live" and state["dropped"] == {}
        assert sorted(v["serialNumber"] for v in state["vehicles"]) == ["r1", "r2", "r3"]


def test_a_vehicle_killed_mid_task_gives_its_task_to_another_through_its_last_will(
        model_file, tmp_path, mosquitto, start_agvs, agv):
    with serving(model_file, tmp_path, mosquitto) as http:
        agvs = vehicles(start_agvs, agv)
        until("the vehicles reported", lambda: robots_idle(http, PAPER))
        slow = work_for(30)
        door = http.post("/tasks", json={"task": "Door", "action": slow}).json()
        assert door["assigned_to"] == ["Robot #2"]
        until("Door underway", lambda: task(http, door["booking"]["id"])["status"]
              == "underway")
        killed = time.monotonic()
        agvs["Robot #2"].kill()
        moved = until("Door reassigned", lambda: (
            t := task(http, door["booking"]["id"]))["assigned_to"] not in ([], ["Robot #2"])
            and t)
        assert time.monotonic() - killed < 5
        robots = {r["name"]: r for r in http.get("/robots").json()}
        assert robots["Robot #2"]["status"] == "offline" and robots["Robot #2"]["task_id"] is None
        assert moved["status"] in ("dispatched", "underway")
        assert any("Robot #2" in e["reason"] and e["type"] == "task_requeued"
                   for e in _events(http))


def test_cancel_round_trip_and_a_factsheet_without_an_action_keeps_a_vehicle_out(
        model_file, tmp_path, mosquitto, start_agvs, agv):
    with serving(model_file, tmp_path, mosquitto) as http:
        # Robot #2's vehicle cannot "weld"; the others can
        weld = {"actionType": "weld", "actionScopes": ["node"], "durationSeconds": 0.5}
        vehicles(start_agvs, agv, **{n: {"actions": [WORK, weld]}
                                     for n in ("Robot #1", "Robot #3")})
        until("the vehicles reported", lambda: robots_idle(http, PAPER))
        welded = http.post("/tasks", json={"task": "Door",
                                           "action": {"actionType": "weld"}}).json()
        assert welded["assigned_to"] != ["Robot #2"]
        why = {r["robot"]: r.get("reason") for r in welded["ranking"]}
        assert why["Robot #2"] == "does not list action weld"
        until("the weld done", lambda: task(http, welded["booking"]["id"])["status"]
              == "completed")
        # a long task canceled: the vehicle is working until it says it stopped
        slow = work_for(60)
        door = http.post("/tasks", json={"task": "Door", "action": slow}).json()
        assert door["assigned_to"] == ["Robot #2"]
        until("Door underway", lambda: task(http, door["booking"]["id"])["status"]
              == "underway")
        canceled = http.post(f"/tasks/{door['booking']['id']}/cancel").json()
        assert canceled["status"] == "canceled"
        assert http.get(f"/robots/{quote('Robot #2')}").json()["status"] == "working"
        until("Robot #2 idle once its vehicle stopped",
              lambda: http.get(f"/robots/{quote('Robot #2')}").json()["status"] == "idle")
        # HTTP robots beside the vehicles, in one fleet
        assert http.post("/robots", json={"name": "Walker", "capabilities": ["Land",
                                                                           "Camera"],
                                          "status": "idle"}).status_code == 201
        robots = {r["name"]: r for r in http.get("/robots").json()}
        assert robots["Walker"]["vda"] is None and len(robots) == 4


def test_a_broker_restarted_mid_run_loses_nothing_and_work_goes_on(
        model_file, tmp_path, mosquitto, start_agvs, agv):
    with serving(model_file, tmp_path, mosquitto) as http:
        vehicles(start_agvs, agv)
        until("the vehicles reported", lambda: robots_idle(http, PAPER))
        mosquitto.restart()
        during = http.post("/tasks", json={"task": "PU"})  # HTTP goes on meanwhile
        assert during.status_code == 201
        after = until("PU completed after the restart", lambda: (
            t := task(http, during.json()["booking"]["id"]))["status"] == "completed" and t,
            timeout=60)
        assert after["reason"].startswith("completed by vehicle socm/")


def _events(http):
    """The whole event log, a JSON page at a time."""
    out, after = [], 0
    while True:
        batch = http.get(f"/events?after={after}&limit=1000").json()
        if not batch:
            return out
        out += batch
        after = out[-1]["seq"]


@pytest.mark.postgres
def test_one_process_of_several_holds_the_session_and_another_takes_over_when_it_dies(
        model_file, tmp_path, mosquitto, start_agvs, agv, postgres):
    pg, _ = postgres
    url = pg.database("vda_failover")
    args = ("--mqtt", mosquitto.url, "--heartbeat-timeout", "60")
    servers = [Server(model_file, url, tmp_path, *args).start() for _ in range(2)]
    pids = {f"{s.proc.pid}": s for s in servers}
    token = servers[0].token  # the first made the database and its admin token
    http = [httpx.Client(base_url=s.url, timeout=10,
                         headers={"Authorization": f"Bearer {token}"}) for s in servers]
    try:
        vehicles(start_agvs, agv)
        until("the vehicles reported", lambda: robots_idle(http[1], PAPER), http=http[1])
        # both processes answer /vda alike; exactly one of them leads
        seen = [h.get("/vda").json() for h in http]
        assert {s["session"] for s in seen} == {"live"} and seen[0]["leader"] == \
            seen[1]["leader"]
        leader = pids[seen[0]["leader"].rpartition(":")[2]]
        other = http[1 - servers.index(leader)]
        first = other.post("/tasks", json={"task": "PU"}).json()  # through the follower
        until("PU completed", lambda: task(other, first["booking"]["id"])["status"]
              == "completed")
        leader.kill()  # SIGKILL: its PostgreSQL session (and advisory lock) goes with it
        until("the other process leads", lambda: (
            v := other.get("/vda").json())["leader"] not in (None, seen[0]["leader"])
            and v["session"] == "live", timeout=20)
        after = other.post("/tasks", json={"task": "Door"}).json()
        done = until("Door completed under the new leader", lambda: (
            t := task(other, after["booking"]["id"]))["status"] == "completed" and t)
        assert done["reason"].startswith("completed by vehicle socm/")
        mine = {e["seq"] for e in _events(other) if e["type"] == "task_dispatched"}
        assert len(mine) == 2  # each task dispatched once, none twice across the handover
    finally:
        for h in http:
            h.close()
        for s in servers:
            s.kill()
