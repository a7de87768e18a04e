"""The simulator at scale: a large fleet and a long stream of tasks, run end to end.

Run:  python benchmarks/bench_simulate.py [--robots 1000] [--tasks 10000] [--rate 10]
                                          [--repeat 3]

For ``socm`` and ``greedy`` it prints the median and largest wall time of the
whole run (the map's training included), the allocators' compute per decision
(median over runs), and what the runs did (completed, wait mean and p95). The
issue's target: 1,000 robots and 10,000 tasks in at most 60 s. The static and
dynamic tables are ``socm simulate bench``'s.
"""

from __future__ import annotations

import argparse

import numpy as np

from socm.sim.bench import mission_row
from socm.sim.missions import generate_mission


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=1000)
    ap.add_argument("--tasks", type=int, default=10_000)
    ap.add_argument("--skills", type=int, default=4)
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    mission = generate_mission(args.tasks, args.robots, args.skills, rate=args.rate, seed=0)
    print(f"{args.robots} robots, {args.tasks} tasks at {args.rate}/s, {args.skills} skills")
    print(f"{'allocator':>9} {'run p50':>8} {'run max':>8} {'per decision':>13} "
          f"{'completed':>10} {'wait mean':>10} {'wait p95':>9}")
    for name in ("socm", "greedy"):
        rows = [mission_row(mission, name, seed=0, time_limit=60.0) for _ in range(args.repeat)]
        walls = [row["wall_seconds"] for row in rows]
        per, last = np.median([row["compute_per_decision"] for row in rows]), rows[-1]
        print(f"{name:>9} {np.median(walls):>7.1f}s {max(walls):>7.1f}s "
              f"{per * 1e3:>10.2f} ms {last['completed']:>10} "
              f"{last['wait_mean']:>9.0f}s {last['wait_p95']:>8.0f}s", flush=True)


if __name__ == "__main__":
    main()
