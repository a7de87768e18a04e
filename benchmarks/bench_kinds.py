"""A decision with many kinds of task waiting: the live fleet's ``ranked`` planner when the
queue holds thousands of distinct queries (each its own allocation and kind).

Run:  python benchmarks/bench_kinds.py [--kinds 5000] [--robots 200]

The fleet core alone (no service, no database): a model trained on a generated
scenario with ``--robots`` robots, all online, and one more robot, offline, that
has every feature. ``--kinds`` tasks are queued, each requiring every feature at
its own weights (policy ``refuse``: a robot alone, in full), so that only the
offline robot could do any and each is a kind of its own (more than the
allocation cache holds, ``MAX_ALLOCATIONS``). Then, timed: a robot's status
reports (busy, then idle again: a robot freed), and submissions of the learned
tasks (which the online robots can do). Prints medians and p99 in ms.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from socm import SOCM
from socm.fleet import Fleet
from socm.fleet.fleet import MAX_ALLOCATIONS
from socm.io.generate import generate_scenario


def ms(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) * 1000


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kinds", type=int, default=5000)
    ap.add_argument("--robots", type=int, default=200)
    ap.add_argument("--reports", type=int, default=400)
    args = ap.parse_args()

    scn = generate_scenario(100, 24, args.robots, seed=0)
    fleet = Fleet(SOCM(random_state=0).fit(scn), heartbeat_timeout=1e9)
    features = list(scn.feature_names)
    for robot in scn.robots:
        fleet.register_robot(robot.name, robot.capabilities, now=0.0)
    fleet.register_robot("spare", features, now=0.0, status="offline")
    t = time.perf_counter()
    with fleet.deferred():
        for i in range(args.kinds):
            fleet.submit({"requires": {f: 0.5 + (i * 7 + j) % 997 / 2000
                                       for j, f in enumerate(features)}}, 1.0,
                         policy="refuse")
    fleet.decide(1.0)
    queued = sum(t.status == "queued" for t in fleet.tasks.values())
    print(f"{args.robots} robots online; {queued:,} tasks queued of {args.kinds:,} "
          f"distinct queries (the allocation cache holds {MAX_ALLOCATIONS:,}), in "
          f"{time.perf_counter() - t:.1f} s")
    names = [r.name for r in scn.robots]
    reports = []
    for k in range(args.reports):
        name, now = names[k % len(names)], 2.0 + k
        t = time.perf_counter()
        fleet.report(name, now, status="charging")
        fleet.report(name, now, status="idle")  # freed: what can it serve?
        reports.append((time.perf_counter() - t) / 2)
    submits = []
    for k in range(args.reports):
        t = time.perf_counter()
        fleet.submit(scn.tasks[k % len(scn.tasks)].id, 1000.0 + k)
        submits.append(time.perf_counter() - t)
    print(f"a status report: p50 {ms(reports, 50):.2f} ms, p99 {ms(reports, 99):.2f} ms")
    print(f"a submission:    p50 {ms(submits, 50):.2f} ms, p99 {ms(submits, 99):.2f} ms")


if __name__ == "__main__":
    main()
