"""Latency of ``socm serve`` as the VDA 5050 master control of 100 virtual AGVs.

Run:  python benchmarks/bench_vda.py [--agvs 100] [--processes 5] [--rate 100]
                                     [--seconds 10] [--kills 2] [--version 2.0.0]

One ``socm serve --mqtt`` (SQLite in a temporary file) on a model trained on a
generated scenario with ``--agvs`` robots, each bound to a virtual AGV of npm's
vda-5050-lib (the tests' harness, ``tests/service/vda``: one Mosquitto on
loopback, the AGVs spread over ``--processes`` node processes so that killing
one leaves the others). The AGVs list an extra action type ``quick`` that runs
``--action-seconds`` (the adapter ticks at 5 Hz, so an order takes 0.2 to 0.4 s
more); tasks carry no location, so the AGVs do not drive. Tasks (``quick``) are
submitted open-loop at ``--rate`` a second for ``--seconds`` (each at its
scheduled time, whether or not earlier ones have been answered), after a warm-up
of ``--warmup`` seconds that is not counted. The load generator (HTTP client,
MQTT subscriber, event stream) and the AGVs share the machine's cores with the
service and the broker.

Measured by an MQTT subscriber of its own (``uagv/v2/+/+/{order,state,connection}``)
and the service's event stream (``GET /events``), both in a process of their own
(beside the load generator's, whose submissions they would otherwise delay, and be
delayed by), all on one clock:

1. order on the wire: from sending ``POST /tasks`` to the order whose
   ``orderId`` is the task's (booking) id arriving from the broker, for the tasks
   assigned in their response (the HTTP round trip is included);
2. completion: from the AGV's state that shows the task's action FINISHED
   arriving to the ``task_completed`` event arriving on the stream (and to the
   event's own time, when the service committed it);
3. reassignment: ``--kills`` times during the run a node process is killed
   (SIGKILL: the broker publishes its AGVs' last wills); for every task its AGVs
   held unfinished, from the last will arriving (and from the kill) to the task's
   order arriving at another AGV.

Also printed: the host's cores, and where its CPU went while tasks were submitted
(the service, the broker, the node processes, the load generator, and any other
processes on the host, which skew every figure). Targets: order on the wire p99
<= 20 ms at 100 tasks/s; reassignment after a last will p99 <= 100 ms.

``--version 2.1.0`` makes socm speak 2.1.0; vda-5050-lib's AGVs speak 2.0.0 only,
so socm drops their messages and the run stops before it starts.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import importlib.util
import json
import math
import multiprocessing
import os
import platform
import random
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import httpx
import numpy as np

from socm import SOCM
from socm.io.generate import generate_scenario

ROOT = Path(__file__).resolve().parent.parent
# The throw-away server is the tests' helper, and the lean HTTP client bench_service's.
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_service import Client  # noqa: E402
from service_helpers import Server  # noqa: E402


def _harness():
    """tests/service/vda/conftest.py (Mosquitto, VirtualAgvs, agv): a conftest is no
    package module, so it is loaded by path."""
    path = ROOT / "tests" / "service" / "vda" / "conftest.py"
    spec = importlib.util.spec_from_file_location("vda_harness", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # (its dataclasses look their module up)
    spec.loader.exec_module(module)
    return module


harness = _harness()

ORDER_P99_MS = 20.0
REASSIGN_P99_MS = 100.0
MANUFACTURER = "socm"
ACTION = "quick"


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) * 1000 if values else float("nan")


def host() -> str:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{os.cpu_count()} cores ({model}), {platform.system()} {platform.release()}"


def cpu_seconds(pid: int) -> float:
    """CPU time (user + system) of process ``pid`` so far; 0 once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def busy_seconds() -> float:
    """CPU time the whole host has spent busy so far (all cores)."""
    values = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = values[3] + values[4]  # idle, iowait
    return (sum(values[:8]) - idle) / os.sysconf("SC_CLK_TCK")


class CpuShares:
    """Where the host's CPU went between :meth:`start` and :meth:`stop`, per part."""

    def __init__(self, parts: dict[str, list[int]]):
        self.parts = parts
        self.last: dict[int, float] = {}

    def _read(self) -> tuple[float, dict[str, float]]:
        for pids in self.parts.values():
            for pid in pids:  # (a process killed keeps what it had used)
                self.last[pid] = max(self.last.get(pid, 0.0), cpu_seconds(pid))
        return busy_seconds(), {name: sum(self.last[pid] for pid in pids)
                                for name, pids in self.parts.items()}

    def note(self) -> None:
        """Read the processes' times now (before one is killed)."""
        self._read()

    def start(self) -> None:
        self.t0, (self.busy0, self.cpu0) = time.perf_counter(), self._read()

    def stop(self) -> None:
        busy, cpu = self._read()
        wall = time.perf_counter() - self.t0
        self.shares = {name: (cpu[name] - self.cpu0[name]) / wall for name in cpu}
        self.shares["other processes"] = max(0.0, (busy - self.busy0) / wall
                                             - sum(self.shares.values()))

    def line(self) -> str:
        return ", ".join(f"{name} {share:.0%}" for name, share in self.shares.items())


@dataclass
class Kill:
    serials: set[str]
    at: float                                          # perf_counter of the SIGKILL
    held: dict[str, str] = field(default_factory=dict)  # task -> serial holding it


class Observer:
    """What the wire and the event stream show, stamped on arrival (perf_counter)."""

    def __init__(self):
        self.sent: dict[str, float] = {}        # task -> POST sent
        self.answered: dict[str, float] = {}    # task -> its answer read
        self.stamped: dict[str, tuple[float, str]] = {}  # task -> (order arrived, its stamp)
        self.at_once: set[str] = set()          # tasks assigned in their POST's answer
        self.orders: dict[str, list[tuple[float, str]]] = {}  # task -> [(arrived, serial)]
        self.finished: dict[str, float] = {}    # task -> its FINISHED state arrived
        self.finished_wall: dict[str, float] = {}
        self.completed: dict[str, float] = {}   # task -> task_completed arrived
        self.completed_commit: dict[str, float] = {}  # task -> the event's own time (unix)
        self.wills: dict[str, float] = {}       # serial -> its last will arrived
        self.errors = 0
        self.requeued = 0

    # -- MQTT ------------------------------------------------------------------------------
    def on_mqtt(self, topic: str, payload: bytes) -> None:
        now = time.perf_counter()
        kind = topic.rsplit("/", 1)[1]
        serial = topic.split("/")[3]
        if kind == "order":
            order = json.loads(payload)
            task = order["orderId"]
            self.orders.setdefault(task, []).append((now, serial))
            self.stamped.setdefault(task, (time.time(), order["timestamp"]))
        elif kind == "state":
            if b'"FINISHED"' not in payload:  # (most states: skip the parse)
                return
            state = json.loads(payload)
            task = state.get("orderId")
            if not task or task in self.finished:
                return
            for action in state.get("actionStates", []):
                if action.get("actionId") == f"{task}-a0" \
                        and action.get("actionStatus") == "FINISHED":
                    self.finished[task] = now
                    self.finished_wall[task] = time.time()
        elif kind == "connection" and b"CONNECTIONBROKEN" in payload:
            self.wills[serial] = now

    # -- the event stream ------------------------------------------------------------------
    def on_event(self, event: dict) -> None:
        if event["type"] == "task_completed" and event["task"] not in self.completed:
            self.completed[event["task"]] = time.perf_counter()
            self.completed_commit[event["task"]] = event["unix_millis_time"] / 1000
        elif event["type"] == "task_requeued":
            self.requeued += 1


async def subscribe(broker, interface: str, observer: Observer, ready: asyncio.Event) -> None:
    import aiomqtt

    async with aiomqtt.Client(broker.host, broker.port, identifier="socm-bench-vda",
                              timeout=10) as client:
        for topic in ("order", "state", "connection"):
            await client.subscribe(f"{interface}/v2/+/+/{topic}", qos=1 if topic ==
                                   "connection" else 0)
        ready.set()
        async for message in client.messages:
            observer.on_mqtt(message.topic.value, bytes(message.payload))


async def stream_events(url: str, token: str, observer: Observer, ready: asyncio.Event) -> None:
    # the whole log: the setup's events come first, and are of no counted task
    async with httpx.AsyncClient(base_url=url, timeout=None, headers={
            "Authorization": f"Bearer {token}", "Accept": "text/event-stream"}) as http, \
            http.stream("GET", "/events", params={"after": 0}) as response:
        ready.set()
        data = None
        async for line in response.aiter_lines():
            if line.startswith("data: "):
                data = line[6:]
            elif not line and data is not None:
                observer.on_event(json.loads(data))
                data = None


async def submit(client: Client, observer: Observer, task: str, i: int, counted: bool) -> None:
    body = {"task": task, "request_id": f"v{i}", "action": {"actionType": ACTION}}
    t = time.perf_counter()
    status, out = await client.call("POST", "/tasks", body)
    if status not in (200, 201):
        observer.errors += 1
        return
    task_id = out["booking"]["id"]
    if counted:
        observer.sent[task_id] = t
        observer.answered[task_id] = time.perf_counter()
        if out["assigned_to"]:
            observer.at_once.add(task_id)


def kill(process, serials: set[str]) -> Kill:
    at = time.perf_counter()
    process.kill()  # SIGKILL: the broker publishes each AGV's last will
    return Kill(serials, at)


def held(kill: Kill, observer: Observer) -> dict[str, str]:
    """The tasks the killed AGVs held unfinished when they were killed (task -> serial):
    the last order of the task before the kill went to one of them, and its action
    had not finished nor the task completed by then."""
    out = {}
    for task, orders in observer.orders.items():
        before = [s for at, s in orders if at < kill.at]
        if before and before[-1] in kill.serials \
                and observer.finished.get(task, math.inf) > kill.at \
                and observer.completed.get(task, math.inf) > kill.at:
            out[task] = before[-1]
    return out


def observe(broker, interface: str, url: str, token: str, conn) -> None:
    """The observers (the MQTT subscriber, the event stream) in a process of their own,
    so that their work does not delay the load generator's submissions nor theirs:
    says "ready" on ``conn``, and at "stop" sends back what they saw. Their stamps
    (perf_counter, the host's monotonic clock) compare with the load generator's."""
    async def main() -> None:
        observer = Observer()
        mqtt_ready, events_ready = asyncio.Event(), asyncio.Event()
        jobs = [asyncio.create_task(subscribe(broker, interface, observer, mqtt_ready)),
                asyncio.create_task(stream_events(url, token, observer, events_ready))]
        await asyncio.wait_for(asyncio.gather(mqtt_ready.wait(), events_ready.wait()), 30)
        conn.send("ready")
        stop = asyncio.Event()
        asyncio.get_running_loop().add_reader(conn.fileno(), stop.set)
        await stop.wait()
        for job in jobs:
            job.cancel()
        await asyncio.gather(*jobs, return_exceptions=True)
        conn.recv()
        conn.send(vars(observer))
    gc.disable()  # (its own collector's pauses would be charged to the service)
    asyncio.run(main())


async def run(args, server: Server, broker, processes, serials: list[set[str]],
              task_ids: list[str], cpu: CpuShares) -> tuple[Observer, list[Kill], float]:
    observer = Observer()
    ours, theirs = multiprocessing.Pipe()
    watcher = multiprocessing.get_context("fork").Process(
        target=observe, args=(broker, args.interface, server.url, server.token, theirs),
        daemon=True)
    watcher.start()
    cpu.parts["observers"] = [watcher.pid]
    loop = asyncio.get_running_loop()
    if await loop.run_in_executor(None, ours.poll, 30) is False:
        raise SystemExit("bench_vda: the observers did not start within 30 s")
    ours.recv()
    client = Client(server.url, server.token, args.connections)
    await client.open()
    rng = random.Random(0)
    total = int(args.rate * (args.warmup + args.seconds))
    first = int(args.rate * args.warmup)
    kill_at = {first + int(args.rate * args.seconds * (k + 1) / (args.kills + 1)): k
               for k in range(args.kills)}
    kills: list[Kill] = []
    pending = []
    start = time.perf_counter()
    for i in range(total):
        delay = start + i / args.rate - time.perf_counter()
        if delay > 0:
            await asyncio.sleep(delay)
        if i == first:
            cpu.start()
        if i in kill_at:
            k = kill_at[i]
            cpu.note()
            kills.append(kill(processes[k], serials[k]))
        pending.append(asyncio.create_task(submit(client, observer, rng.choice(task_ids), i,
                                                  i >= first)))
    await asyncio.gather(*pending)
    cpu.stop()
    elapsed = time.perf_counter() - start - args.warmup
    # drain: until no task is open (or a while has passed)
    deadline = time.perf_counter() + 30
    while time.perf_counter() < deadline:
        _, open_tasks = await client.call("GET", "/tasks?status=queued&status=dispatched"
                                                 "&status=underway&limit=1")
        if not open_tasks:
            break
        await asyncio.sleep(0.1)
    await asyncio.sleep(0.5)  # (the last events on their way to the observers)
    client.close()
    ours.send("stop")
    seen = await loop.run_in_executor(None, ours.recv)
    watcher.join(10)
    for name, value in seen.items():
        if name not in ("sent", "answered", "at_once", "errors"):
            setattr(observer, name, value)
    for k in kills:
        k.held = held(k, observer)
    return observer, kills, elapsed


def report(args, observer: Observer, kills: list[Kill], elapsed: float, cpu: CpuShares
           ) -> None:
    counted = list(observer.sent)
    wire = [observer.orders[t][0][0] - observer.sent[t] for t in observer.at_once
            if t in observer.orders]
    done = [t for t in counted if t in observer.finished and t in observer.completed]
    to_stream = [observer.completed[t] - observer.finished[t] for t in done]
    to_commit = [observer.completed_commit[t] - observer.finished_wall[t] for t in done]
    print(f"submitted {len(counted)} tasks in {elapsed:.1f} s ({len(counted) / elapsed:.1f} "
          f"tasks/s), {len(observer.at_once)} assigned in their response, "
          f"{sum(t in observer.completed for t in counted)} completed, {observer.errors} "
          f"HTTP errors, {observer.requeued} requeued")
    print(f"CPU while submitting (1 core = 100%, {os.cpu_count()} in all): {cpu.line()}")
    print(f"{'':44} {'n':>5} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8}")

    def row(what: str, values: list[float]) -> None:
        print(f"{what:44} {len(values):>5} {pct(values, 50):>8.1f} {pct(values, 99):>8.1f} "
              f"{max(values, default=float('nan')) * 1000:>8.1f}")

    row("POST /tasks -> order at the AGV", wire)
    row("  POST /tasks -> its answer", [observer.answered[t] - observer.sent[t]
                                        for t in observer.at_once])
    row("  its answer -> the order at the AGV",
        [observer.orders[t][0][0] - observer.answered[t] for t in observer.at_once
         if t in observer.orders])
    queued = [observer.orders[t][0][0] - observer.sent[t] for t in counted
              if t not in observer.at_once and t in observer.orders]
    row("  (tasks that waited in the queue)", queued)
    row("  the order's timestamp -> at the AGV (ms resolution)",
        [at - datetime.fromisoformat(stamp).timestamp()
         for at, stamp in observer.stamped.values()])
    row("FINISHED state -> task_completed on stream", to_stream)
    row("FINISHED state -> task_completed committed", to_commit)
    from_will, from_kill, lost = [], [], 0
    for k in kills:
        for task, serial in k.held.items():
            later = [a for a, s in observer.orders.get(task, []) if a > k.at
                     and s not in k.serials]
            if not later:
                lost += task not in observer.completed  # (not: it finished in time)
                continue
            from_kill.append(later[0] - k.at)
            if serial in observer.wills:
                from_will.append(later[0] - observer.wills[serial])
    row("last will -> reassigned order at another AGV", from_will)
    row("SIGKILL -> reassigned order at another AGV", from_kill)
    if kills:
        print(f"  ({len(kills)} kill(s) of {len(kills[0].serials)} AGVs, "
              f"{sum(len(k.held) for k in kills)} tasks held unfinished, {lost} never "
              "reassigned)")
    verdict = {True: "PASS", False: "MISS"}
    p99 = pct(wire, 99)
    print(f"target: order on the wire p99 <= {ORDER_P99_MS:g} ms at {args.rate:g} tasks/s: "
          f"{p99:.1f} ms {verdict[p99 <= ORDER_P99_MS]}")
    p99 = pct(from_will, 99)
    print(f"target: reassignment after a last will p99 <= {REASSIGN_P99_MS:g} ms: "
          f"{p99:.1f} ms {verdict[p99 <= REASSIGN_P99_MS]}")


def until(what: str, check, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while not check():
        if time.monotonic() > deadline:
            raise SystemExit(f"bench_vda: {what}: not within {timeout:g} s")
        time.sleep(0.2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--agvs", type=int, default=100)
    ap.add_argument("--processes", type=int, default=5, help="node processes for the AGVs")
    ap.add_argument("--rate", type=float, default=100.0, help="tasks per second")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--warmup", type=float, default=2.0, help="seconds not counted")
    ap.add_argument("--kills", type=int, default=2, help="node processes killed mid-run")
    ap.add_argument("--action-seconds", type=float, default=0.1)
    ap.add_argument("--version", choices=["2.0.0", "2.1.0"], default="2.0.0")
    ap.add_argument("--tasks", type=int, default=50, help="learned tasks of the model")
    ap.add_argument("--features", type=int, default=12)
    ap.add_argument("--connections", type=int, default=32)
    ap.add_argument("--interface", default="uagv")
    args = ap.parse_args()
    if not 0 <= args.kills < args.processes:
        ap.error("--kills must leave a node process")

    root = Path(tempfile.mkdtemp(prefix="socm-bench-vda-"))
    scn = generate_scenario(args.tasks, args.features, args.agvs, seed=0)
    serial_of = {r.name: f"agv{i:03d}" for i, r in enumerate(scn.robots)}
    scn = scn.with_robots([{"name": r.name, "capabilities": r.capabilities,
                            "vda": {"manufacturer": MANUFACTURER,
                                    "serialNumber": serial_of[r.name]}}
                           for r in scn.robots])
    model = root / "model.npz"
    SOCM(random_state=0).fit(scn).save(model)
    quick = {"actionType": ACTION, "actionScopes": ["node"],
             "durationSeconds": args.action_seconds}
    entries = [harness.agv(serial_of[r.name], 2.0 * (i % 10), 2.0 * (i // 10),
                           manufacturer=MANUFACTURER, actions=[quick], speed=10.0)
               for i, r in enumerate(scn.robots)]

    print(f"host: {host()}; the load generator, the {args.processes} node processes of "
          "AGVs and Mosquitto share it with the service")
    print(f"socm serve --mqtt, SQLite, VDA 5050 {args.version}; {args.agvs} virtual AGVs "
          f"(vda-5050-lib) in {args.processes} node processes; {args.rate:g} tasks/s for "
          f"{args.seconds:g} s (+{args.warmup:g} s warm-up), action {ACTION} of "
          f"{args.action_seconds:g} s, no travel; {args.kills} process(es) killed mid-run")
    broker = harness.Mosquitto().start()
    server = None
    processes = []
    try:
        server = Server(model, f"sqlite:///{root / 'fleet.db'}", root, "--mqtt", broker.url,
                        "--heartbeat-timeout", "60", "--vda-version", args.version,
                        "--vda-interface", args.interface).start()
        share = -(-len(entries) // args.processes)
        groups = [entries[i:i + share] for i in range(0, len(entries), share)]
        for group in groups:
            processes.append(harness.VirtualAgvs(broker, group, root, interface=args.interface,
                                                 state_interval=30.0,
                                                 visualization_interval=0).start(60))
        serials = [{e["serialNumber"] for e in group} for group in groups]
        http = httpx.Client(base_url=server.url, timeout=10,
                            headers={"Authorization": f"Bearer {server.token}"})

        def ready() -> bool:
            robots = http.get("/robots").json()
            return sum(r["status"] == "idle" and ACTION in (r["actions"] or [])
                       for r in robots) == args.agvs

        until(f"all {args.agvs} vehicles idle, their factsheets read (the virtual AGVs "
              "speak VDA 5050 2.0.0 only)", ready, 60)
        http.close()
        gc.collect()
        gc.disable()  # the load generator's own collector pauses would be charged
        cpu = CpuShares({"service": [server.proc.pid], "broker": [broker.proc.pid],
                         "AGVs (node)": [p.proc.pid for p in processes],
                         "load generator": [os.getpid()]})
        observer, kills, elapsed = asyncio.run(run(args, server, broker, processes, serials,
                                                   [t.id for t in scn.tasks], cpu))
        gc.enable()
        report(args, observer, kills, elapsed, cpu)
    finally:
        for process in processes:
            process.stop()
        if server is not None:
            server.kill()
        broker.stop()
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
