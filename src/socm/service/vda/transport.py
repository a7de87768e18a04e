"""socm as a VDA 5050 master control: the fleet's MQTT session (aiomqtt), beside the
HTTP routers and driving the same store, so vehicles and HTTP robots are one fleet.

One process of a fleet holds the session at a time (:meth:`Dialect.leadership
<socm.service.store.dialect.Dialect.leadership>`: an advisory lock on
PostgreSQL, a file lock beside a SQLite database); the others wait and one
takes over within a second when the holder dies. The leader:

- subscribes to ``INTERFACE/v2/+/+/{state,connection,factsheet}`` and turns each
  valid message of a vehicle bound to a robot into the robot's report and its
  task's progress (:mod:`socm.service.vda.mapping`); a bound vehicle that comes
  online is asked for its factsheet unless a retained one is there, and the
  action types its factsheet lists become the robot's (it takes only tasks of
  those); a vehicle nobody bound is onboarded by the capability rules when
  given (:mod:`socm.service.vda.capabilities`), else listed as unbound;
- follows the event log (:mod:`socm.service.store.follow`) and sends an order
  for every task dispatched to a vehicle, and ``cancelOrder`` for a task that
  is canceled or taken from a vehicle still connected; an order a vehicle's
  state does not show is sent again (orders travel at QoS 0);
- drops every message that is not valid (bounded size, JSON, the standard's
  schema, the topic's serial number, a ``headerId`` that goes back without the
  vehicle reconnecting, an unknown vehicle), counts it, and logs it once per
  vehicle per minute; none changes the fleet;
- keeps what it sees (vehicles, counts) in the database once a second, for any
  process to answer ``GET /vda`` and ``GET /robots?unbound=true``;
- retries a broker that goes away, with backoff: meanwhile vehicles go stale as
  any robot does, and what HTTP acknowledges is never lost.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import socket
import time
import uuid
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from ...core.errors import InputError
from ...fleet import Fleet
from ..store import FleetStore
from ..store.follow import follow
from . import mapping, messages
from .capabilities import CapabilityRules

__all__ = ["DROPS", "VdaConfig", "VdaTransport"]

log = logging.getLogger("socm.vda")

#: Seconds: how often a vehicle's order not shown in its state is sent again, how
#: often what the leader sees is written down, and the longest backoff.
RESEND, SNAPSHOT, MAX_BACKOFF = 5.0, 1.0, 10.0
#: A vehicle's problems are logged once a minute at most.
LOG_EVERY = 60.0
_INBOUND = ("state", "connection", "factsheet")

#: Why an inbound message is dropped: the counts of ``GET /vda``'s ``dropped``.
DROPS: dict[str, str] = {
    **{code: why for code, why in messages.CODES.items()
       if code not in ("unknown_topic", "not_in_version")},  # (checked first; writing only)
    "wrong_topic": "the topic is not interface/v2/manufacturer/serialNumber/"
                   "{state,connection,factsheet}",
    "wrong_vehicle": "the message names another vehicle than its topic",
    "header_backwards": "the headerId is not above the vehicle's last on that topic "
                        "(and the vehicle did not reconnect)",
    "unknown_vehicle": "no robot is this vehicle (it is listed unbound and gets no work)",
}
_OUTBOUND: dict[str, type[messages.Order] | type[messages.InstantActions]] = {
    "order": messages.Order, "instantActions": messages.InstantActions}


@dataclass(frozen=True)
class VdaConfig:
    """How to reach the broker and speak the protocol."""

    host: str
    port: int = 1883
    username: str | None = None
    password: str | None = None
    interface: str = "uagv"
    version: str = "2.0.0"
    rules: CapabilityRules | None = None

    @classmethod
    def parse(cls, url: str, *, username: str | None = None,
              password_file: Path | None = None, interface: str = "uagv",
              version: str = "2.0.0", rules: CapabilityRules | None = None) -> VdaConfig:
        parts = urlsplit(url)
        if parts.scheme != "mqtt" or not parts.hostname:
            raise InputError(f"an MQTT broker is mqtt://HOST[:PORT], got {url!r}",
                             ("--mqtt",), code="invalid_input")
        if version not in messages.SUPPORTED_VERSIONS:
            raise InputError(f"VDA 5050 version {version!r}: one of "
                             f"{', '.join(messages.SUPPORTED_VERSIONS)}", ("--vda-version",),
                             code="invalid_choice")
        password = None
        if password_file is not None:
            try:
                password = password_file.read_text(encoding="utf-8").strip()
            except OSError as exc:
                raise InputError(f"cannot read the password file: {exc.strerror}",
                                 ("--mqtt-password-file",), code="not_found") from None
        return cls(parts.hostname, parts.port or 1883, username, password, interface,
                   version, rules)


@dataclass
class _Vehicle:
    """What the leader knows of one vehicle."""

    manufacturer: str
    serial: str
    robot: str | None = None                   # the fleet's robot it is
    connection: str = "UNKNOWN"
    last_state: dict[str, Any] | None = None
    factsheet: dict[str, Any] | None = None
    asked_factsheet: float = -RESEND  # when (instant actions sent before it listens are lost)
    header_in: dict[str, int] = field(default_factory=dict)
    header_out: Counter[str] = field(default_factory=Counter)
    sent: dict[str, float] = field(default_factory=dict)   # task -> when its order went
    sent_as: dict[str, int] = field(default_factory=dict)  # task -> its order's headerId
    done: set[str] = field(default_factory=set)            # tasks it reported ended
    canceling: set[str] = field(default_factory=set)
    last_seen: float = 0.0
    logged: float = -LOG_EVERY

    @property
    def key(self) -> str:
        return f"{self.manufacturer}/{self.serial}"

    @property
    def binding(self) -> dict[str, str]:
        """The ``vda`` binding of the robot it is."""
        return {"manufacturer": self.manufacturer, "serialNumber": self.serial}


class VdaTransport:
    """The fleet's VDA 5050 session (see the module): ``await transport.run(stopping)``
    as a task of the service's lifespan."""

    def __init__(self, store: FleetStore, config: VdaConfig,
                 clock: Callable[[], float] = time.time):
        self.store, self.config, self.clock = store, config, clock
        self.vehicles: dict[str, _Vehicle] = {}
        self.dropped: Counter[str] = Counter()
        self.received = 0
        self.leading = False
        self._client: Any = None
        self._factsheets = 0

    # -- the session ----------------------------------------------------------------------
    async def run(self, stopping: asyncio.Event) -> None:
        import aiomqtt

        lead = self.store.dialect.leadership("vda")
        backoff = 0.5
        try:
            while not stopping.is_set():
                if not await asyncio.to_thread(lead.try_acquire):
                    await _wait(stopping, 1.0)
                    continue
                self.leading = True
                try:
                    async with aiomqtt.Client(
                            self.config.host, self.config.port,
                            username=self.config.username, password=self.config.password,
                            identifier=f"socm-{uuid.uuid4().hex[:12]}", keepalive=10,
                            # small messages at once: with Nagle's rule, one sent while
                            # another is unacknowledged waits for the broker's delayed
                            # ACK (40 ms on Linux)
                            socket_options=[(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)]
                            ) as client:
                        self._client, backoff = client, 0.5
                        log.info("VDA 5050: connected to %s:%s", self.config.host,
                                 self.config.port)
                        await self._session(client, stopping)
                except (aiomqtt.MqttError, InputError) as exc:  # (the database away, ...)
                    what = "the broker is away" if isinstance(exc, aiomqtt.MqttError) \
                        else "the session failed"
                    log.warning("VDA 5050: %s (%s); again in %.1f s", what, exc, backoff)
                    await _wait(stopping, backoff)
                    backoff = min(MAX_BACKOFF, backoff * 2)
                finally:
                    self._client = None
        finally:
            self.leading = False
            await asyncio.to_thread(lead.release)

    async def _session(self, client: Any, stopping: asyncio.Event) -> None:
        prefix = f"{self.config.interface}/v2/+/+/"
        for topic in _INBOUND:
            await client.subscribe(prefix + topic, qos=1 if topic == "connection" else 0)
        start = await self.store.run(self.store.committed_seq)
        jobs = [asyncio.create_task(self._inbound(client)),
                asyncio.create_task(self._outbound(start, stopping)),
                asyncio.create_task(self._periodic(stopping)),
                asyncio.create_task(stopping.wait())]
        try:  # until stopped, or the broker goes away (the receiving job's MqttError)
            done, _ = await asyncio.wait(jobs, return_when=asyncio.FIRST_COMPLETED)
            for job in done:
                if not job.cancelled() and job.exception() is not None:
                    raise job.exception()  # type: ignore[misc]
        finally:
            for job in jobs:
                job.cancel()
            await asyncio.gather(*jobs, return_exceptions=True)

    async def _inbound(self, client: Any) -> None:
        async for message in client.messages:
            self.received += 1
            try:
                await self.handle(str(message.topic), bytes(message.payload),
                                  bool(getattr(message, "retain", False)))
            except InputError as exc:  # a command the fleet refused: logged, not fatal
                log.warning("VDA 5050: %s", exc)
            # The next message, if queued, comes without a pause (asyncio.Queue.get):
            # a burst of states would keep orders and requests waiting behind it.
            await asyncio.sleep(0)

    async def _outbound(self, after: int, stopping: asyncio.Event) -> None:
        while not stopping.is_set():
            try:
                async for batch in follow(self.store, after, stopping):
                    for event in batch:
                        await self.on_event(event)
                        after = event["seq"]
            except InputError as exc:  # fallen behind: on from the last event handled
                if exc.code != "too_slow":
                    raise
                log.warning("VDA 5050: the event log ran ahead; resuming after %d", after)

    async def _periodic(self, stopping: asyncio.Event) -> None:
        """Once a second: what the leader sees, written down; and the factsheets asked
        for and not come (a request sent before a vehicle listens is lost)."""
        while not stopping.is_set():
            await _wait(stopping, SNAPSHOT)
            await self.store.run(self.store.save_transport, "vda", self.snapshot())
            for vehicle in list(self.vehicles.values()):
                if self._wanted(vehicle) and vehicle.connection == "ONLINE" \
                        and vehicle.factsheet is None \
                        and self.clock() - vehicle.asked_factsheet > RESEND:
                    await self._ask_factsheet(vehicle)

    # -- inbound --------------------------------------------------------------------------
    async def handle(self, topic: str, payload: bytes, retained: bool = False) -> None:
        """One inbound message: checked, then what it says applied to the fleet."""
        parts = topic.split("/")
        if len(parts) != 5 or parts[0] != self.config.interface or parts[1] != "v2" \
                or parts[4] not in _INBOUND:
            return self._drop("wrong_topic", None, topic)
        _, _, manufacturer, serial, kind = parts
        try:
            message = messages.parse(kind, payload, version=self.config.version)
        except messages.VdaMessageError as exc:
            return self._drop(exc.code, f"{manufacturer}/{serial}", str(exc))
        data = message.model_dump(mode="json", by_alias=True, exclude_none=True)
        if (data.get("manufacturer"), data.get("serialNumber")) != (manufacturer, serial):
            return self._drop("wrong_vehicle", f"{manufacturer}/{serial}",
                              "the message names another vehicle than its topic")
        vehicle = self._vehicle(manufacturer, serial)
        header = int(data.get("headerId", 0))
        seen = vehicle.header_in.get(kind)
        said = data.get("connectionState") if kind == "connection" else None
        reconnected = said == "ONLINE"
        # a last will is written when the vehicle connects: its headerId is older
        will = said == "CONNECTIONBROKEN"
        if seen is not None and header <= seen and not (reconnected or will or retained):
            return self._drop("header_backwards", vehicle.key,
                              f"{kind} headerId {header} after {seen}")
        if reconnected:
            vehicle.header_in.clear()
        vehicle.header_in[kind] = header
        vehicle.last_seen = self.clock()
        await getattr(self, f"_on_{kind}")(vehicle, data, retained)

    def _vehicle(self, manufacturer: str, serial: str) -> _Vehicle:
        key = f"{manufacturer}/{serial}"
        vehicle = self.vehicles.get(key)
        if vehicle is None:
            vehicle = self.vehicles[key] = _Vehicle(manufacturer, serial)
        return vehicle

    async def _robot(self, vehicle: _Vehicle) -> str | None:
        """The fleet's robot the vehicle is (looked up again: an admin may bind it)."""
        binding = vehicle.binding
        vehicle.robot = await self.store.run(self.store.read,
                                             lambda fleet, now: fleet.by_vda(binding))
        return vehicle.robot

    def _wanted(self, vehicle: _Vehicle) -> bool:
        """Is the vehicle's factsheet of use: it is a robot, or the rules may onboard it?"""
        return vehicle.robot is not None or self.config.rules is not None

    async def _on_connection(self, vehicle: _Vehicle, data: dict[str, Any],
                             retained: bool) -> None:
        vehicle.connection = data["connectionState"]
        robot = await self._robot(vehicle)
        if vehicle.connection == "ONLINE" and self._wanted(vehicle):
            await self._ask_factsheet(vehicle)
        elif robot is not None and not retained:
            # OFFLINE, or CONNECTIONBROKEN (its last will): offline at once
            await self._report(robot, status="offline")

    async def _on_factsheet(self, vehicle: _Vehicle, data: dict[str, Any],
                            retained: bool) -> None:
        vehicle.factsheet = data
        robot = await self._robot(vehicle)
        listed = [a.get("actionType") for a in
                  (data.get("protocolFeatures") or {}).get("agvActions") or []]
        actions = [a for a in listed if isinstance(a, str)] or None
        onboarded = robot is None and self.config.rules is not None
        if onboarded:
            assert self.config.rules is not None
            robot = await self._onboard(vehicle, self.config.rules.capabilities(data))
        if robot is not None and actions is not None:
            await self._report(robot, actions=actions)
        if onboarded and vehicle.last_state is not None:
            await self._on_state(vehicle, vehicle.last_state, retained)  # where it is now

    async def _onboard(self, vehicle: _Vehicle, capabilities: dict[str, float]) -> str:
        name = vehicle.key.replace("/", " ")
        binding = vehicle.binding

        def command(fleet: Fleet, now: float) -> tuple[None, list[Any]]:
            if fleet.by_vda(binding) is not None or name in fleet.robots:
                return None, []
            return None, fleet.register_robot(name, capabilities, now, vda=binding)

        await self.store.commit(command)
        log.info("VDA 5050: onboarded %s as robot %r: %s", vehicle.key, name,
                 ", ".join(capabilities) or "no features")
        vehicle.robot = name
        return name

    async def _on_state(self, vehicle: _Vehicle, data: dict[str, Any], retained: bool
                        ) -> None:
        vehicle.last_state = data
        if vehicle.connection in ("UNKNOWN", "OFFLINE", "CONNECTIONBROKEN"):
            vehicle.connection = "ONLINE"  # (a state is the vehicle being there)
        report = mapping.state_report(data)
        # (its battery and location are the robot's current state, not events: the
        # fleet's own rule, Fleet.report_changes)
        status = report.status
        if vehicle.canceling:
            for canceled in list(vehicle.canceling):
                if mapping.progress(data, canceled).kind == "canceled":
                    vehicle.canceling.discard(canceled)
            if vehicle.canceling and status == "idle":
                status = "working"  # until the vehicle says its canceled order stopped
        given = _given(status=status, battery=report.battery, location=report.location)
        binding, store = vehicle.binding, self.store

        def reported() -> tuple[str | None, str | None, str | None]:
            """The robot the vehicle is (looked up again: an admin may bind it), told
            the state; and its task with the task's status. One call of the store's,
            as a state message comes several times a second per vehicle."""
            found = store.read(lambda fleet, now: _robot_and_task(fleet, binding))
            if found[0] is not None:
                store.report(found[0], **given)
            return found

        robot, task_id, task_status = await self.store.run(reported)
        vehicle.robot = robot
        wanted = self._wanted(vehicle) and vehicle.factsheet is None
        if wanted and self.clock() - vehicle.asked_factsheet > RESEND:
            await self._ask_factsheet(vehicle)  # (again, if the first went unanswered)
        if robot is None:  # listed (unbound), and its state changes nothing
            return self._drop("unknown_vehicle", vehicle.key, "no robot is this vehicle")
        if task_id is not None:
            await self._progress(vehicle, robot, task_id, data, task_status)

    async def _progress(self, vehicle: _Vehicle, robot: str, task_id: str,
                        state: dict[str, Any], status: str | None = None) -> None:
        """What the vehicle's ``state`` says of its task ``task_id`` (whose ``status``, as
        last read, spares a write when the state changes nothing: a vehicle repeats
        RUNNING at every state while it works)."""
        step = mapping.progress(state, task_id, vehicle.sent_as.get(task_id))
        name = f"vehicle {vehicle.key}"
        if step.kind == "canceled" or (
                step.kind == "running" and status not in (None, "dispatched")) or (
                step.kind in ("finished", "failed", "rejected")
                and status not in (None, "dispatched", "underway")):
            return  # (already so, or nothing to do: the command below would do nothing)

        def command(fleet: Fleet, now: float) -> tuple[None, list[Any]]:
            task = fleet.tasks.get(task_id)
            if task is None or robot not in task.assigned_to:
                return None, []
            if step.kind == "running" and task.status == "dispatched":
                return None, fleet.start(task_id, now, by=name)
            if step.kind == "finished" and task.status in ("dispatched", "underway"):
                vehicle.done.add(task_id)
                members = [fleet.robots[n] for n in task.assigned_to if n in fleet.robots]
                if any(m.vda is not None and m.name != robot for m in members):
                    return None, []  # a team: done when its last vehicle is (below)
                return None, fleet.complete(task_id, now, by=name)
            if step.kind == "failed" and task.status in ("dispatched", "underway"):
                return None, fleet.fail(task_id, now, step.why, by=name)
            if step.kind == "rejected" and task.status in ("dispatched", "underway"):
                return None, fleet.reject(task_id, robot, now, f"{name} rejected the order "
                                          f"({step.why})")
            return None, []

        if step.kind is None:
            if task_id not in vehicle.sent or self.clock() - vehicle.sent[task_id] > RESEND:
                await self._send_order(vehicle, task_id)  # it does not show the order
            return
        await self.store.commit(command)
        if step.kind == "finished":
            await self._team_done(task_id, name)

    async def _team_done(self, task_id: str, by: str) -> None:
        """A team's task is completed when every member vehicle has finished."""
        def command(fleet: Fleet, now: float) -> tuple[None, list[Any]]:
            task = fleet.tasks.get(task_id)
            if task is None or task.status not in ("dispatched", "underway"):
                return None, []
            for name in task.assigned_to:
                robot = fleet.robots.get(name)
                if robot is not None and robot.vda is not None:
                    vehicle = self.vehicles.get(f"{robot.vda['manufacturer']}/"
                                                f"{robot.vda['serialNumber']}")
                    if vehicle is None or task_id not in vehicle.done:
                        return None, []
            return None, fleet.complete(task_id, now, by=by)

        await self.store.commit(command)

    async def _report(self, robot: str, **state: Any) -> None:
        await self.store.report_async(robot, **_given(**state))

    # -- outbound -------------------------------------------------------------------------
    async def on_event(self, event: dict[str, Any]) -> None:
        """An event of the log: orders and cancellations for the vehicles it concerns."""
        kind, task_id = event["type"], event.get("task")
        if task_id is None:
            return
        if kind == "task_dispatched":
            for name in event["data"]["robots"]:
                vehicle = await self._vehicle_of(name)
                if vehicle is not None:
                    vehicle.done.discard(task_id)
                    await self._send_order(vehicle, task_id)
        elif kind in ("task_canceled", "task_requeued", "task_failed"):
            for vehicle in self.vehicles.values():
                if task_id in vehicle.sent and task_id not in vehicle.done:
                    await self._cancel(vehicle, task_id)

    async def _vehicle_of(self, robot: str) -> _Vehicle | None:
        binding = await self.store.run(self.store.read,
                                       lambda fleet, now: fleet.robots[robot].vda
                                       if robot in fleet.robots else None)
        if binding is None:
            return None
        vehicle = self._vehicle(binding["manufacturer"], binding["serialNumber"])
        vehicle.robot = robot
        return vehicle

    async def _send_order(self, vehicle: _Vehicle, task_id: str) -> None:
        def what(fleet: Fleet, now: float) -> tuple[Any, Any] | None:
            task = fleet.tasks.get(task_id)
            if task is None or task.status not in ("dispatched", "underway"):
                return None
            return task.action, task.location

        found = await self.store.run(self.store.read, what)
        if found is None:
            return
        action, location = found
        state = vehicle.last_state or {}
        report = mapping.state_report(state) if state else None
        position = state.get("agvPosition")
        body = mapping.order(task_id, action, report.last_node if report else "", location,
                             report.map_id if report else None,
                             position if position and "x" in position else None)
        vehicle.sent[task_id] = self.clock()
        vehicle.sent_as[task_id] = vehicle.header_out["order"]
        await self._publish(vehicle, "order", body)

    async def _cancel(self, vehicle: _Vehicle, task_id: str) -> None:
        vehicle.canceling.add(task_id)
        vehicle.sent.pop(task_id, None)
        await self._publish(vehicle, "instantActions",
                            mapping.cancel_order(task_id, vehicle.header_out["instantActions"]))

    async def _ask_factsheet(self, vehicle: _Vehicle) -> None:
        if vehicle.factsheet is not None:
            return  # (a retained one came with the subscription)
        vehicle.asked_factsheet = self.clock()
        self._factsheets += 1
        await self._publish(vehicle, "instantActions",
                            mapping.factsheet_request(self._factsheets))

    async def _publish(self, vehicle: _Vehicle, topic: str, body: dict[str, Any]) -> None:
        if self._client is None:
            return  # the broker is away: the state of the vehicle, later, asks again
        header = {"headerId": vehicle.header_out[topic],
                  "timestamp": messages.format_timestamp(
                      datetime.fromtimestamp(self.clock(), UTC)),
                  "version": self.config.version, "manufacturer": vehicle.manufacturer,
                  "serialNumber": vehicle.serial}
        vehicle.header_out[topic] += 1
        model = _OUTBOUND[topic].model_validate({**header, **body})
        await self._client.publish(f"{self.config.interface}/v2/{vehicle.key}/{topic}",
                                   messages.encode(model, self.config.version), qos=0)

    # -- what it sees ---------------------------------------------------------------------
    def _drop(self, code: str, vehicle: str | None, why: str) -> None:
        assert code in DROPS, code
        self.dropped[code] += 1
        known = self.vehicles.get(vehicle or "")
        now = self.clock()
        if known is None or now - known.logged >= LOG_EVERY:
            if known is not None:
                known.logged = now
            log.warning("VDA 5050: dropped a message of %s: %s (%s)", vehicle or "?", why,
                        code)

    def snapshot(self) -> dict[str, Any]:
        """What the leader sees: counts, and each vehicle (bound or not)."""
        return {"leader": _PROCESS, "received": self.received, "dropped": dict(self.dropped),
                "vehicles": [{"manufacturer": v.manufacturer, "serialNumber": v.serial,
                              "robot": v.robot, "connection": v.connection,
                              "last_seen": v.last_seen, "factsheet": v.factsheet is not None}
                             for v in self.vehicles.values()]}


#: This process, as ``GET /vda`` names the leader.
_PROCESS = f"{socket.gethostname()}:{os.getpid()}"


def _given(**state: Any) -> dict[str, Any]:
    """What a report says: the parts of ``state`` that are not ``None``."""
    return {k: v for k, v in state.items() if v is not None}


def _robot_and_task(fleet: Fleet, binding: dict[str, str]
                    ) -> tuple[str | None, str | None, str | None]:
    """The robot that is the vehicle ``binding``, its task and the task's status."""
    name = fleet.by_vda(binding)
    task_id = None if name is None else fleet.robots[name].task
    task = None if task_id is None else fleet.tasks.get(task_id)
    return name, task_id, None if task is None else task.status


async def _wait(stopping: asyncio.Event, seconds: float) -> None:
    with contextlib.suppress(TimeoutError):
        await asyncio.wait_for(stopping.wait(), seconds)

