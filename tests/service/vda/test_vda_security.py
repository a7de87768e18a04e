"""The broker setup of ``socm vda credentials`` on a real Mosquitto: each vehicle speaks
only for itself and hears only its own orders; socm's user hears every vehicle and
orders every vehicle; nobody logs in without their password.

A publish the ACL denies is dropped without a word (MQTT 3.1.1; a QoS 1 one is still
acknowledged), so "it does not arrive" is asserted after a message sent later on the
same connection did arrive, and a short wait more. An observer (a user of the tests
that may read every topic) sees what the broker lets through.
"""

from __future__ import annotations

import asyncio
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import httpx
import pytest
from service_helpers import Server, free_port, until

import socm
from socm.service.vda.credentials import Credentials, Vehicle, write_credentials

pytestmark = [pytest.mark.mqtt]

A, B = Vehicle("socm", "a"), Vehicle("socm", "b")
OBSERVER = "observer"  # not the command's: the tests' witness of what gets through
QUIET = 1.0  # seconds a message that must not arrive is waited for


def topic(vehicle: Vehicle, name: str) -> str:
    return f"uagv/v2/{vehicle.key}/{name}"


@pytest.fixture
def fleet(mosquitto_factory):
    """``(broker, credentials, login)``: a Mosquitto with the command's users and ACL
    for vehicles socm/a and socm/b (and the observer); ``login(user)`` is the options
    of a probe that logs in as ``user``."""
    creds = Credentials.generate([A, B])
    users = {**creds.passwords, OBSERVER: "observer-pw"}
    acl = creds.acl() + f"\nuser {OBSERVER}\ntopic read #\n"
    broker = mosquitto_factory(users=users, acl=acl)

    def login(user: str) -> dict[str, str]:
        return {"broker": broker, "username": user, "password": users[user]}

    return broker, creds, login


async def settle() -> None:
    """Wait ``QUIET`` seconds: what the broker would still deliver has come by then."""
    await asyncio.sleep(QUIET)


@pytest.mark.anyio
async def test_a_vehicle_s_own_messages_reach_socm_and_those_for_another_do_not(
        fleet, mqtt_probe):
    broker, creds, login = fleet
    async with mqtt_probe(*(f"uagv/v2/+/+/{t}" for t in ("state", "connection", "factsheet")),
                          **login("socm")) as socm_user, \
            mqtt_probe("uagv/#", **login(OBSERVER)) as observer, \
            mqtt_probe("uagv/v2/+/+/state", **login(A.user)) as a:
        for name in ("state", "connection", "factsheet", "visualization"):
            await a.publish(topic(B, name), {"from": "a", "as": "b"}, qos=1)
        for name in ("state", "connection", "factsheet", "visualization"):
            await a.publish(topic(A, name), {"from": "a"}, qos=1)
        for name in ("state", "connection", "factsheet"):
            got = await socm_user.wait_for(topic(A, name))
            assert got.payload == {"from": "a"}
        await observer.wait_for(topic(A, "visualization"))
        await settle()
        assert socm_user.received(f"uagv/v2/{B.key}/#") == []
        assert observer.received(f"uagv/v2/{B.key}/#") == []
        # a vehicle reads no state, not even its own
        assert a.received("#") == []


@pytest.mark.anyio
async def test_a_vehicle_hears_only_its_own_orders(fleet, mqtt_probe):
    broker, creds, login = fleet
    async with mqtt_probe("uagv/#", **login(OBSERVER)) as observer, \
            mqtt_probe(topic(B, "order"), topic(B, "instantActions"), "uagv/#",
                       topic(A, "order"), **login(A.user)) as a, \
            mqtt_probe(topic(B, "order"), topic(B, "instantActions"),
                       **login(B.user)) as b, \
            mqtt_probe(**login("socm")) as socm_user:
        await socm_user.publish(topic(B, "order"), {"orderId": "for-b"}, qos=1)
        await socm_user.publish(topic(B, "instantActions"), {"to": "b"}, qos=1)
        await socm_user.publish(topic(A, "order"), {"orderId": "for-a"}, qos=1)
        assert (await b.wait_for(topic(B, "order"))).payload == {"orderId": "for-b"}
        await b.wait_for(topic(B, "instantActions"))
        assert (await a.wait_for(topic(A, "order"))).payload == {"orderId": "for-a"}
        await observer.wait_for(topic(A, "order"))
        await settle()
        assert a.received(f"uagv/v2/{B.key}/#") == []
        assert [m.topic for m in a.received("#")] == [topic(A, "order")]


@pytest.mark.anyio
async def test_a_vehicle_orders_nobody_not_even_itself(fleet, mqtt_probe):
    broker, creds, login = fleet
    async with mqtt_probe("uagv/#", **login(OBSERVER)) as observer, \
            mqtt_probe(topic(A, "order"), topic(A, "instantActions"), **login(A.user)) as a, \
            mqtt_probe(topic(B, "order"), topic(B, "instantActions"), **login(B.user)) as b:
        for target in (A, B):
            await a.publish(topic(target, "order"), {"orderId": "by-a"}, qos=1)
            await a.publish(topic(target, "instantActions"), {"by": "a"}, qos=1)
        await a.publish(f"uagv/v2/{A.key}/anything", {"by": "a"}, qos=1)
        await a.publish("elsewhere", {"by": "a"}, qos=1)
        await a.publish(topic(A, "state"), {"control": True}, qos=1)  # allowed: it arrives
        await observer.wait_for(topic(A, "state"))
        await settle()
        assert [m.topic for m in observer.received("#")] == [topic(A, "state")]
        assert a.received("#") == [] and b.received("#") == []


@pytest.mark.anyio
async def test_socm_s_user_orders_but_does_not_speak_for_a_vehicle(fleet, mqtt_probe):
    broker, creds, login = fleet
    async with mqtt_probe("uagv/#", **login(OBSERVER)) as observer, \
            mqtt_probe(topic(A, "order"), "uagv/v2/+/+/order", **login("socm")) as socm_user:
        await socm_user.publish(topic(A, "state"), {"forged": True}, qos=1)
        await socm_user.publish(topic(A, "connection"), {"forged": True}, qos=1)
        await socm_user.publish(topic(A, "order"), {"orderId": "o1"}, qos=1)
        await observer.wait_for(topic(A, "order"))
        await settle()
        assert [m.topic for m in observer.received("#")] == [topic(A, "order")]
        assert socm_user.received("#") == []  # it writes orders, it does not read them


@pytest.mark.anyio
async def test_nobody_logs_in_without_their_own_password(fleet, mqtt_probe):
    import aiomqtt

    broker, creds, login = fleet
    wrong = [{}, {"username": A.user, "password": "wrong"},
             {"username": A.user, "password": creds.passwords[B.user]},
             {"username": "socm", "password": creds.passwords[A.user]},
             {"username": "socm/c", "password": creds.passwords[A.user]}]
    for options in wrong:
        with pytest.raises(aiomqtt.MqttError):
            async with mqtt_probe("#", broker=broker, **options):
                pass
    async with mqtt_probe(**login(A.user)), mqtt_probe(**login("socm")):
        pass  # the right ones do


def _owner() -> tuple[int, int] | None:
    if os.geteuid() != 0:
        return None
    try:
        user = pwd.getpwnam("mosquitto")
    except KeyError:
        pytest.skip("as root, Mosquitto drops to a 'mosquitto' user this machine lacks")
    return user.pw_uid, user.pw_gid


@pytest.mark.anyio
async def test_the_written_files_run_mosquitto_as_they_are(mqtt_probe):
    """The command's own mosquitto.conf, hashed passwords and password files."""
    binary = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
    if not Path(binary).exists() or shutil.which("mosquitto_passwd") is None:
        pytest.skip("mosquitto and mosquitto_passwd are not installed")
    import aiomqtt

    # outside pytest's (root-only) tree: as root, Mosquitto reads the files as its user
    out = Path(tempfile.mkdtemp(prefix="socm-credentials-"))
    proc = None
    try:
        port = free_port()
        creds = Credentials.generate([A, B])
        written = write_credentials(creds, out / "broker", port=port)
        assert written.hashed
        owner = _owner()
        if owner:
            for path in [out, out / "broker", *written.files]:
                os.chown(path, *owner)
        conf = out / "broker" / "mosquitto.conf"
        conf.write_text(conf.read_text().replace(f"listener {port}",
                                                 f"listener {port} 127.0.0.1"))
        proc = subprocess.Popen([binary, "-c", str(conf)], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + 15
        while True:
            if proc.poll() is not None:
                raise AssertionError(f"mosquitto stopped: {proc.stdout.read().decode()}")
            try:
                with socket.create_connection(("127.0.0.1", port), 0.5):
                    break
            except OSError:
                assert time.monotonic() < deadline, "mosquitto did not listen"
                time.sleep(0.05)
        broker = SimpleNamespace(host="127.0.0.1", port=port)

        def password(name: str) -> str:
            return (out / "broker" / name).read_text().strip()

        with pytest.raises(aiomqtt.MqttError):
            async with mqtt_probe("#", broker=broker):
                pass
        async with mqtt_probe("uagv/v2/+/+/state", broker=broker, username="socm",
                              password=password("master.password")) as socm_user, \
                mqtt_probe(broker=broker, username=A.user,
                           password=password(A.password_file)) as a:
            await a.publish(topic(B, "state"), {"as": "b"}, qos=1)
            await a.publish(topic(A, "state"), {"as": "a"}, qos=1)
            await socm_user.wait_for(topic(A, "state"))
            await settle()
            assert socm_user.received(topic(B, "state")) == []
    finally:
        if proc is not None:
            proc.terminate()
            proc.wait(timeout=10)
        shutil.rmtree(out, ignore_errors=True)


PAPER = {"Robot #1": "r1", "Robot #2": "r2", "Robot #3": "r3"}


@pytest.mark.slow
def test_socm_serve_on_a_secured_broker_and_a_vehicle_with_its_own_login_do_a_task(
        tmp_path, mosquitto_factory, start_agvs, agv):
    data = socm.Scenario.model_validate(socm.load_scenario("paper").to_data())
    scenario = data.with_robots([
        {"name": r.name, "capabilities": r.capabilities,
         "vda": {"manufacturer": "socm", "serialNumber": PAPER[r.name]}}
        for r in data.robots])
    model = tmp_path / "paper-vda.npz"
    socm.SOCM(random_state=0).fit(scenario).save(model)
    from socm.service.vda.credentials import vehicles_of

    creds = Credentials.generate(vehicles_of(model))
    broker = mosquitto_factory(users=creds.passwords, acl=creds.acl())
    secret = tmp_path / "master.password"
    secret.write_text(creds.passwords["socm"] + "\n")
    server = Server(model, f"sqlite:///{tmp_path / 'fleet.db'}", tmp_path,
                    "--mqtt", broker.url, "--mqtt-username", "socm",
                    "--mqtt-password-file", str(secret), "--heartbeat-timeout", "60").start()
    http = httpx.Client(base_url=server.url, timeout=10,
                        headers={"Authorization": f"Bearer {server.token}"})
    try:
        r2 = Vehicle("socm", "r2")
        start_agvs([agv("r2", 2.0, 0.0, speed=4.0,
                        actions=[{"actionType": "work", "actionScopes": ["node"]}])],
                   broker=broker, username=r2.user, password=creds.passwords[r2.user])
        until("Robot #2 reported and listed its actions", lambda: (
            r := http.get("/robots/Robot%20%232").json())["status"] == "idle" and r["actions"])
        made = http.post("/tasks", json={"task": "Door", "location": {"x": 2.0, "y": 6.0}})
        assert made.status_code == 201, made.text
        task_id = made.json()["booking"]["id"]
        done = until("Door completed", lambda: (
            t := http.get(f"/tasks/{task_id}").json())["status"] == "completed" and t)
        assert done["assigned_to"] == ["Robot #2"]
        assert done["reason"] == "completed by vehicle socm/r2"
        state = http.get("/vda").json()
        assert state["session"] == "live" and state["dropped"] == {}
    finally:
        http.close()
        server.kill()
