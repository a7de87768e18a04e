"""Start-up of a fleet service that has run a long time: from its latest snapshot and the
events after it, against a replay of the whole log.

Run:  python benchmarks/bench_startup.py [--tasks 100000] [--filler 1000000]

Builds a SQLite fleet as the service writes it: 200 robots and ``--tasks`` tasks,
each submitted, dispatched, started and completed through the fleet core, the
robots reporting once a second over the day the tasks take (their battery and
location are heartbeat state; a report is an event only when the battery crosses a
tenth of a charge). ``--filler`` more ``robot_reported`` events stand for a log
written before heartbeats were state (one event per report): a day of 200
robots at 1 Hz is 1.7e7 of them. Then, each in a fresh process: the time to open
the store (``FleetStore.open``: migrate, load the latest snapshot, replay the tail,
read the heartbeats) and its peak memory, with the service's own snapshot, and
with the snapshots deleted (the whole log replayed). Target: <= 5 s and <= 500 MB.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import sqlalchemy as sa

from socm import SOCM
from socm.fleet import Fleet
from socm.io.generate import generate_scenario
from socm.service import FleetStore, db

OPEN = """
import json, resource, sys, time
from socm.service import FleetStore
t = time.perf_counter()
store = FleetStore(sys.argv[1])
store.open()
took = time.perf_counter() - t
print(json.dumps({"seconds": took, "seq": store.fleet.seq, "tasks": len(store.fleet.tasks),
                  "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def build(url: str, model_file: Path, robots: list[str], tasks: int, filler: int) -> int:
    store = FleetStore(url)
    store.open(model_file.read_bytes(), "model.npz")
    fleet: Fleet = store.fleet
    rng = np.random.default_rng(0)
    task_ids = list(fleet.model.scenario_.task_ids)
    batch = []

    def flush() -> None:
        with store.write_engine.begin() as conn:
            fleet.seq = store.log.append(conn, batch, fleet.seq)
        batch.clear()

    now, battery = 0.0, dict.fromkeys(robots, 1.0)
    for name in robots:
        batch += fleet.report(name, now, status="idle", battery=1.0)
    for i in range(tasks):
        now += 86400.0 / tasks
        task, events = fleet.submit(task_ids[int(rng.integers(len(task_ids)))], now)
        batch += events
        if task.assigned_to:
            batch += fleet.start(task.id, now)
            batch += fleet.complete(task.id, now + 1.0)
        name = robots[i % len(robots)]  # the day's reports: battery drains, recharges
        battery[name] = 1.0 if battery[name] < 0.2 else battery[name] - 0.002
        batch += fleet.report(name, now, battery=battery[name],
                              location={"x": float(i % 100), "y": 0.0})
        if len(batch) >= 20_000:
            flush()
    flush()
    store.save_snapshot()
    seq = fleet.seq
    store.close()
    if filler:  # old-style reports, before the tasks' events in time but after in seq
        engine = sa.create_engine(url)
        with engine.begin() as conn:
            rows = ({"seq": seq + k, "type": "robot_reported", "time": 0.0,
                     "robot": robots[k % len(robots)], "task": None, "reason": "reported",
                     "data": {"battery": 0.5}} for k in range(1, filler + 1))
            chunk = []
            for row in rows:
                chunk.append(row)
                if len(chunk) == 100_000:
                    conn.execute(db.events.insert(), chunk)
                    chunk.clear()
            if chunk:
                conn.execute(db.events.insert(), chunk)
        engine.dispose()
        store = FleetStore(url)  # the snapshot again, after the filler
        store.open()
        store.save_snapshot()
        store.close()
    return seq + filler


def opened(url: str) -> dict:
    out = subprocess.run([sys.executable, "-c", OPEN, url], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", type=int, default=200)
    ap.add_argument("--tasks", type=int, default=100_000)
    ap.add_argument("--filler", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix="socm-bench-startup-"))
    scn = generate_scenario(100, 24, args.robots, seed=0)
    model_file = root / "model.npz"
    SOCM(random_state=0).fit(scn).save(model_file)
    url = f"sqlite:///{root / 'fleet.db'}"
    try:
        measure(url, model_file, root, scn, args)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def measure(url: str, model_file: Path, root: Path, scn, args) -> None:
    t = time.perf_counter()
    events = build(url, model_file, [r.name for r in scn.robots], args.tasks, args.filler)
    size = (root / "fleet.db").stat().st_size / 2**20
    print(f"a log of {events:,} events ({args.tasks:,} tasks through the fleet core, "
          f"{args.filler:,} filler reports), {size:,.0f} MB, built in "
          f"{time.perf_counter() - t:.0f} s")
    print(f"{'start-up':36} {'median s':>9} {'max s':>7} {'peak MB':>8}")
    for what in ("from the latest snapshot", "the whole log (no snapshot)"):
        if what.startswith("the whole"):
            engine = sa.create_engine(url)
            with engine.begin() as conn:
                conn.execute(db.snapshots.delete())
            engine.dispose()
        runs = [opened(url) for _ in range(args.repeat)]
        seconds = [r["seconds"] for r in runs]
        print(f"{what:36} {np.median(seconds):>9.2f} {max(seconds):>7.2f} "
              f"{max(r['rss_mb'] for r in runs):>8.0f}", flush=True)
    print("target: start-up <= 5 s, memory <= 500 MB")


if __name__ == "__main__":
    main()
