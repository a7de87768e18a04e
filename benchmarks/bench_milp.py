"""The exact optimum of static MRTA instances: how often HiGHS proves it, and how fast.

Run:  python benchmarks/bench_milp.py [--instances 25] [--time-limit 60]

For each size (tasks/robots/skills) it draws seeded instances of the Sadcher
benchmark's kind (``socm.io.generate.generate_instance``), solves each
with ``socm.planners.milp.solve_milp`` and replays the routes to check the
makespan. Prints, per size: how many were proven optimal, feasible only, or
unsolved, the solve time (median, 90th percentile, max) and the mean makespan.
"""

from __future__ import annotations

import argparse

import numpy as np

from socm.io.generate import generate_instance
from socm.planners.milp import solve_milp
from socm.sim.missions import replay_routes

SIZES = ((6, 2, 2), (8, 3, 3), (10, 3, 3), (12, 4, 4), (15, 4, 4))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instances", type=int, default=25)
    ap.add_argument("--time-limit", type=float, default=60.0)
    args = ap.parse_args()
    print(f"{'size':>9} {'optimal':>8} {'feasible':>9} {'none':>5} {'p50 s':>7} {'p90 s':>7} "
          f"{'max s':>7} {'makespan':>9}")
    for size in SIZES:
        status, seconds, makespans = [], [], []
        for seed in range(args.instances):
            instance = generate_instance(*size, seed=seed)
            result = solve_milp(instance, time_limit=args.time_limit)
            status.append(result.status)
            seconds.append(result.seconds)
            if result.routes is not None:
                replayed = replay_routes(instance, result.routes).makespan
                assert abs(replayed - result.makespan) < 1e-6, (size, seed)
                makespans.append(result.makespan)
        print(f"{'/'.join(map(str, size)):>9} {status.count('optimal'):>8} "
              f"{status.count('feasible'):>9} {status.count('none'):>5} "
              f"{np.median(seconds):>7.2f} {np.percentile(seconds, 90):>7.2f} "
              f"{max(seconds):>7.2f} {np.mean(makespans):>9.1f}", flush=True)


if __name__ == "__main__":
    main()
