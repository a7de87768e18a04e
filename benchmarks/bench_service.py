"""Latency and throughput of ``socm serve`` on loopback, under a live fleet's load.

Run:  python benchmarks/bench_service.py [--robots 200] [--rates 100,200,300,400]
      python benchmarks/bench_service.py --postgres --servers 2

One service process (or ``--workers N``) on SQLite (or a throw-away PostgreSQL
cluster, ``--postgres``), started as ``socm serve`` on a model trained on a
generated scenario with ``--robots`` robots; the load generator shares the
machine's cores with it. Every robot reports its state once a second (a
heartbeat, ``PUT /robots/{name}/state``); tasks are submitted open-loop at a
steady rate (each at its scheduled time, whether or not earlier ones have been
answered, so a slow answer cannot hide the ones queued behind it), and a robot
completes its task ``--task-seconds`` after it heard of it, freeing itself: at
once from the submission's answer, or, for a task that waited in the queue,
from the answer to its next report.

Prints, for each rate: the latency from a submission to the response that
carries its assignment (p50, p99, max), the heartbeat latency (p50, p99), the
share of tasks assigned in their response, and the highest rate whose
submission p99 is at most 25 ms. Then: the time to take a robot that holds a
task offline and have the task reassigned (the response to that report is sent
after the task is requeued and dispatched, and committed).
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import json
import multiprocessing
import os
import random
import sys
import tempfile
import time
from pathlib import Path
from urllib.parse import quote, urlsplit

import httptools
import numpy as np

from socm import SOCM
from socm.io.generate import generate_scenario

# The throw-away server and PostgreSQL cluster are the tests' own helpers.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from service_helpers import Postgres, Server  # noqa: E402

P99_TARGET_MS = 25.0


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) * 1000 if values else float("nan")


class _Connection(asyncio.Protocol):
    """One keep-alive HTTP/1.1 connection, one request at a time, parsed by httptools
    (uvicorn's parser): a load generator lean enough to leave the cores to the service.
    httpx spends a core on a few hundred requests a second."""

    def __init__(self):
        self.parser = httptools.HttpResponseParser(self)
        self.body: list[bytes] = []
        self.waiter: asyncio.Future | None = None

    def connection_made(self, transport) -> None:
        self.transport = transport

    def data_received(self, data: bytes) -> None:
        self.parser.feed_data(data)

    def on_body(self, body: bytes) -> None:
        self.body.append(body)

    def on_message_complete(self) -> None:
        body, self.body = b"".join(self.body), []
        self.waiter.set_result((self.parser.get_status_code(), body))

    def connection_lost(self, exc) -> None:
        if self.waiter is not None and not self.waiter.done():
            self.waiter.set_exception(ConnectionError("the service closed the connection"))


class Client:
    """A pool of :class:`_Connection` to one service (or several processes of one, the
    connections dealt among them in turn), with a bearer token."""

    def __init__(self, urls: list[str], token: str, connections: int):
        self.urls, self.token, self.size = urls, token, connections
        self.idle: asyncio.Queue = asyncio.Queue()

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        for i in range(self.size):
            parts = urlsplit(self.urls[i % len(self.urls)])
            _, conn = await loop.create_connection(_Connection, parts.hostname, parts.port)
            conn.head = f"Host: {parts.netloc}\r\nAuthorization: Bearer {self.token}\r\n"
            self.idle.put_nowait(conn)

    async def call(self, method: str, path: str, body=None) -> tuple[int, object]:
        data = b"" if body is None else json.dumps(body).encode()
        conn = await self.idle.get()
        try:
            conn.waiter = asyncio.get_running_loop().create_future()
            conn.transport.write(
                f"{method} {quote(path, safe='/?&=')} HTTP/1.1\r\n{conn.head}Content-Type: "
                f"application/json\r\nContent-Length: {len(data)}\r\n\r\n".encode() + data)
            status, raw = await conn.waiter
        finally:
            self.idle.put_nowait(conn)
        return status, (json.loads(raw) if raw else None)

    def close(self) -> None:
        while not self.idle.empty():
            self.idle.get_nowait().transport.close()


class Fleet:
    """The robots' side and the submitters, on one asyncio loop."""

    def __init__(self, client: Client, robots: list[str], task_ids: list[str],
                 task_seconds: float):
        self.http = client
        self.robots, self.task_ids, self.task_seconds = robots, task_ids, task_seconds
        self.beats: list[float] = []
        self.submits: list[float] = []
        self.assigned = 0
        self.errors = 0
        self.running = True
        self.rng = random.Random(0)
        # a robot hears of its task in the submission's answer or, for one that waited
        # in the queue, in the answer to its next report (its state names the task)
        self.working: set[str] = set()
        self.jobs: set[asyncio.Task] = set()

    async def heartbeat(self, name: str, offset: float) -> None:
        await asyncio.sleep(offset)
        path = f"/robots/{name}/state"
        while self.running:
            t = time.perf_counter()
            status, robot = await self.http.call("PUT", path, {"status": "idle"})
            self.beats.append(time.perf_counter() - t)
            self.errors += status != 200
            if status == 200 and robot["task_id"] is not None:  # dispatched from the queue
                self.work(robot["task_id"])
            await asyncio.sleep(max(0.0, 1.0 - (time.perf_counter() - t)))

    def work(self, task_id: str) -> None:
        """Do a task (once, however the robot heard of it) and report it complete."""
        if task_id in self.working:
            return
        self.working.add(task_id)

        async def do() -> None:
            await asyncio.sleep(self.task_seconds)
            await self.http.call("POST", f"/tasks/{task_id}/complete")
        self.jobs.add(job := asyncio.create_task(do()))
        job.add_done_callback(self.jobs.discard)

    async def submit(self, i: int) -> None:
        t = time.perf_counter()
        status, task = await self.http.call("POST", "/tasks", {
            "task": self.rng.choice(self.task_ids), "request_id": f"b{i}"})
        self.submits.append(time.perf_counter() - t)
        if status not in (200, 201):
            self.errors += 1
            return
        if task["assigned_to"]:
            self.assigned += 1
            self.work(task["booking"]["id"])

    async def at_rate(self, rate: float, seconds: float, first: int) -> int:
        """Submit ``rate`` tasks a second for ``seconds``; returns the next request number."""
        start = time.perf_counter()
        pending = []
        n = int(rate * seconds)
        for k in range(n):
            delay = start + k / rate - time.perf_counter()
            if delay > 0:
                await asyncio.sleep(delay)
            pending.append(asyncio.create_task(self.submit(first + k)))
        await asyncio.gather(*pending)
        return first + n


def followers(url: str, token: str, n: int) -> None:
    """``n`` open event streams (``GET /events``, following) whose events are read and
    dropped, as dashboards would keep them: in a process of their own, so that
    reading them does not delay the load generator's own measurements."""
    async def main() -> None:
        parts = urlsplit(url)

        async def one() -> None:
            reader, writer = await asyncio.open_connection(parts.hostname, parts.port)
            writer.write(f"GET /events?after=0 HTTP/1.1\r\nHost: {parts.netloc}\r\n"
                         f"Authorization: Bearer {token}\r\nAccept: text/event-stream"
                         "\r\n\r\n".encode())
            while await reader.read(65536):
                pass
        await asyncio.gather(*(one() for _ in range(n)))
    asyncio.run(main())


async def queue_the_undoable(client: Client, n: int, features: list[str]) -> None:
    """``n`` tasks that wait in the queue for good: each needs every feature in full
    (policy ``refuse``), which only a robot that is offline has."""
    await client.call("POST", "/robots", {"name": "spare", "capabilities": features})
    await client.call("PUT", "/robots/spare/state", {"status": "offline"})
    body = {"requires": features, "policy": "refuse"}

    async def some(k: int) -> None:
        for i in range(k, n, 64):
            status, task = await client.call("POST", "/tasks", {**body, "request_id": f"q{i}"})
            assert status in (200, 201) and task["status"] == "queued", task
    t = time.perf_counter()
    await asyncio.gather(*(some(k) for k in range(64)))
    print(f"queued {n:,} tasks only the offline robot could do, in "
          f"{time.perf_counter() - t:.0f} s", flush=True)


async def read_robots(client: Client, into: list[float], fleet: Fleet) -> None:
    """``GET /robots`` ten times a second, as a dashboard polls it."""
    while fleet.running:
        t = time.perf_counter()
        await client.call("GET", "/robots")
        into.append(time.perf_counter() - t)
        await asyncio.sleep(0.1)


async def run(urls: list[str], token: str, robots: list[str], task_ids: list[str],
              features: list[str], args) -> None:
    url = urls[0]
    client = Client(urls, token, args.connections)
    await client.open()
    readers = None
    if args.followers:
        readers = multiprocessing.Process(target=followers,
                                          args=(url, token, args.followers), daemon=True)
        readers.start()
        await asyncio.sleep(2.0)  # (every stream open and caught up)
    fleet = Fleet(client, robots, task_ids, args.task_seconds)
    for name in robots:  # online before the clock starts
        await client.call("PUT", f"/robots/{name}/state", {"status": "idle"})
    if args.queued:
        await queue_the_undoable(client, args.queued, features)
    reads: list[float] = []
    reader = asyncio.create_task(read_robots(client, reads, fleet))
    beats = [asyncio.create_task(fleet.heartbeat(n, i / len(robots)))
             for i, n in enumerate(robots)]
    await asyncio.sleep(1.5)
    number = 0
    best = previous = None
    print(f"{'tasks/s':>8} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'beat p50':>9} "
          f"{'beat p99':>9} {'GET /robots p99':>16} {'assigned':>9} {'errors':>7}")
    for rate in args.rates:
        fleet.submits.clear()
        fleet.beats.clear()
        reads.clear()
        fleet.assigned = fleet.errors = 0
        number = await fleet.at_rate(rate, args.seconds, number)
        subs, hb = fleet.submits, fleet.beats
        p99 = pct(subs, 99)
        print(f"{rate:>8g} {pct(subs, 50):>8.1f} {p99:>8.1f} {max(subs) * 1000:>8.1f} "
              f"{pct(hb, 50):>9.1f} {pct(hb, 99):>9.1f} {pct(reads, 99):>16.1f} "
              f"{fleet.assigned / len(subs):>9.0%} "
              f"{fleet.errors:>7}", flush=True)
        held = p99 <= P99_TARGET_MS and fleet.errors == 0 and fleet.assigned >= 0.99 * len(subs)
        if held and best == previous:  # the highest rate up to which every rate held
            best = rate
        previous = rate
        await asyncio.sleep(args.task_seconds + 0.5)  # let the robots finish
    print(f"highest rate up to which every rate kept p99 <= {P99_TARGET_MS:g} ms (and 99% "
          "assigned at once): "
          f"{best if best is not None else 'none'} tasks/s")
    # reassignment: a robot holding a task drops; the report's answer comes after the
    # task is requeued and dispatched again, and committed
    for _ in range(300):  # the queue drains first (robots finish what the last rate left)
        _, queued = await client.call("GET", "/tasks?status=queued&status=dispatched"
                                             "&status=underway&limit=1")
        if not queued:
            break
        await asyncio.sleep(0.1)
    drops, moved = [], 0
    for i in range(args.drops):
        _, task = await client.call("POST", "/tasks", {"task": task_ids[i % len(task_ids)]})
        if not task["assigned_to"]:
            continue
        holder = task["assigned_to"][0]
        t = time.perf_counter()
        await client.call("PUT", f"/robots/{holder}/state", {"status": "offline"})
        drops.append(time.perf_counter() - t)
        _, after = await client.call("GET", f"/tasks/{task['booking']['id']}")
        moved += after["status"] == "dispatched" and after["assigned_to"] != task["assigned_to"]
        await client.call("PUT", f"/robots/{holder}/state", {"status": "idle"})
        await client.call("POST", f"/tasks/{task['booking']['id']}/cancel")
    if drops:
        print(f"reassignment after a drop: p50 {pct(drops, 50):.1f} ms, p99 "
              f"{pct(drops, 99):.1f} ms, max {max(drops) * 1000:.1f} ms over {len(drops)} "
              f"drops ({moved} reassigned at once)")
    fleet.running = False
    await asyncio.gather(*beats, reader)
    client.close()
    if readers is not None:
        readers.terminate()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", type=int, default=200)
    ap.add_argument("--tasks", type=int, default=100, help="learned tasks of the model")
    ap.add_argument("--features", type=int, default=24)
    ap.add_argument("--rates", type=lambda s: [float(x) for x in s.split(",")],
                    default=[100, 200, 300, 400])
    ap.add_argument("--seconds", type=float, default=6.0, help="per rate")
    ap.add_argument("--task-seconds", type=float, default=0.5)
    ap.add_argument("--drops", type=int, default=50)
    ap.add_argument("--connections", type=int, default=128)
    ap.add_argument("--workers", type=int, default=1,
                    help="worker processes of one socm serve (one socket: the kernel does "
                         "not deal keep-alive connections among them evenly)")
    ap.add_argument("--servers", type=int, default=1,
                    help="socm serve processes on one PostgreSQL, each on its port, the "
                         "connections dealt among them (as behind a load balancer)")
    ap.add_argument("--queued", type=int, default=0,
                    help="tasks no online robot can do, queued before the rates")
    ap.add_argument("--followers", type=int, default=0,
                    help="event streams kept open and read throughout")
    ap.add_argument("--postgres", action="store_true", help="a throw-away PostgreSQL cluster")
    args = ap.parse_args()

    root = Path(tempfile.mkdtemp(prefix="socm-bench-"))
    scn = generate_scenario(args.tasks, args.features, args.robots, seed=0)
    model = root / "model.npz"
    SOCM(random_state=0).fit(scn).save(model)
    if args.followers:  # (past the default bounds on open streams)
        for name in ("SOCM_MAX_STREAMS", "SOCM_MAX_STREAMS_PER_TOKEN"):
            os.environ[name] = str(max(256, args.followers + 16))
    pg = Postgres() if args.postgres else None
    db = pg.start() if pg else f"sqlite:///{root / 'fleet.db'}"
    if args.servers > 1 and not pg:
        ap.error("--servers needs --postgres (SQLite is one host's file)")
    servers = [Server(model, db, root, "--workers", str(args.workers)).start()]
    servers += [Server(model, db, root, "--workers", str(args.workers)).start()
                for _ in range(args.servers - 1)]
    backend = "PostgreSQL" if pg else "SQLite"
    shape = (f"{args.servers} socm serve processes" if args.servers > 1
             else f"{args.workers} process(es)")
    print(f"socm serve: {backend}, {shape}, {args.robots} robots, "
          f"{args.tasks} learned tasks x {args.features} features; each robot reports at 1 "
          f"Hz, tasks last {args.task_seconds:g} s, {args.followers} event followers")
    # the load generator's own collector pauses would be charged to the service
    gc.collect()
    gc.disable()
    try:
        asyncio.run(run([s.url for s in servers], servers[0].token,
                        [r.name for r in scn.robots], [t.id for t in scn.tasks],
                        list(scn.feature_names), args))
    finally:
        for server in servers:
            server.kill()
        if pg:
            pg.stop()


if __name__ == "__main__":
    main()
