"""``socm simulate bench``: every allocator on static instances against the MILP
optimum, on a mission over time with failures, and at scale.

- Static: seeded instances of the Sadcher benchmark's kind per size; each
  allocator's makespan, its gap to the MILP's (``makespan / optimum - 1``; the
  MILP's status says whether it is proven), and its compute time.
- Dynamic: a Poisson stream of tasks on a generated fleet with robots failing;
  every allocator but ``milp``: completion, waits, makespan, reassignment.
- Scale: a large fleet and a long stream, ``socm`` and ``greedy``: the whole
  run's wall time (the map's training included).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..io.generate import generate_instance
from ..planners import PLANNERS
from .missions import generate_mission
from .simulate import Mission, simulate

__all__ = ["FULL", "QUICK", "SimBenchPlan", "mission_row", "run_simulate_bench",
           "simulate_markdown", "write_simulate_bench"]


@dataclass(frozen=True)
class SimBenchPlan:
    sizes: tuple[tuple[int, int, int], ...]          # tasks, robots, skills
    instances: int                                   # per size
    dynamic: tuple[int, int, int, float]             # tasks, robots, skills, rate
    failures: tuple[tuple[float, int], ...]          # (time, robot number)
    scale: tuple[int, int, int, float]
    scale_allocators: tuple[str, ...] = ("socm", "greedy")

    def describe(self) -> str:
        sizes = ", ".join("/".join(map(str, s)) for s in self.sizes)
        d, s = self.dynamic, self.scale
        return (f"static {sizes} x {self.instances} instances; dynamic {d[0]} tasks, "
                f"{d[1]} robots, {len(self.failures)} failures; scale {s[1]:,} robots, "
                f"{s[0]:,} tasks")

    @property
    def runs(self) -> int:
        online = [a for a in PLANNERS if a != "milp"]
        return (len(self.sizes) * self.instances * len(PLANNERS) + len(online)
                + len(self.scale_allocators))


FULL = SimBenchPlan(((6, 2, 2), (8, 3, 3), (10, 3, 3)), 25, (500, 20, 4, 0.15),
                    ((800.0, 3), (1600.0, 11)), (10_000, 1_000, 4, 10.0))
QUICK = SimBenchPlan(((6, 2, 2), (8, 3, 3)), 3, (60, 8, 3, 0.1), ((200.0, 1),),
                     (600, 60, 3, 1.0))


def run_simulate_bench(plan: SimBenchPlan, *, seed: int = 0, time_limit: float = 60.0,
                       progress=None) -> dict:
    """The bench's figures as plain data (``simulate.json``)."""
    done = 0

    def tick() -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, plan.runs)

    static = []
    for size in plan.sizes:
        runs: dict[str, list] = {name: [] for name in PLANNERS}
        for i in range(plan.instances):
            mission = Mission.from_instance(generate_instance(*size, seed=seed + i))
            for name in PLANNERS:
                runs[name].append(simulate(mission, name, seed=seed, time_limit=time_limit))
                tick()
        best = np.array([r.makespan for r in runs["milp"]])
        for name, results in runs.items():
            gap = np.array([r.makespan for r in results]) / best - 1
            compute = [r.compute_seconds for r in results]
            static.append({
                "size": "/".join(map(str, size)), "allocator": name,
                "gap_mean": float(gap.mean()), "gap_max": float(gap.max()),
                "at_optimum": int(np.sum(gap < 1e-9)), "instances": len(results),
                "compute_p50": float(np.median(compute)), "compute_max": float(max(compute)),
                **({"proven": sum(r.status == "optimal" for r in results)}
                   if name == "milp" else {})})
    n_tasks, n_robots, n_skills, rate = plan.dynamic
    mission = generate_mission(n_tasks, n_robots, n_skills, rate=rate, seed=seed).failing(
        [(at, f"robot_{k}") for at, k in plan.failures])
    dynamic = []
    for name in PLANNERS:
        if name == "milp":
            continue
        dynamic.append(mission_row(mission, name, seed, time_limit, ends=True))
        tick()
    n_tasks, n_robots, n_skills, rate = plan.scale
    mission = generate_mission(n_tasks, n_robots, n_skills, rate=rate, seed=seed)
    scale = []
    for name in plan.scale_allocators:
        scale.append(mission_row(mission, name, seed, time_limit))
        tick()
    return {"plan": plan.describe(), "seed": seed, "static": static,
            "dynamic": {"tasks": plan.dynamic[0], "robots": plan.dynamic[1],
                        "skills": plan.dynamic[2], "rate": plan.dynamic[3],
                        "failures": [[at, f"robot_{k}"] for at, k in plan.failures],
                        "runs": dynamic},
            "scale": {"tasks": plan.scale[0], "robots": plan.scale[1],
                      "skills": plan.scale[2], "rate": plan.scale[3], "runs": scale}}


def mission_row(mission: Mission, name: str, seed: int, time_limit: float,
                ends: bool = False) -> dict:
    """One run of ``mission`` with allocator ``name`` as a row of the bench: its result,
    losses, reassignment times and wall time (with ``ends``: when each task ended)."""
    started = time.perf_counter()
    result = simulate(mission, name, seed=seed, time_limit=time_limit)
    wall = time.perf_counter() - started
    row = {k: v for k, v in result.to_dict().items() if k != "failures"}
    row.update(lost=result.lost, reassign_seconds=result.reassign_seconds,
               wall_seconds=wall)
    if ends:  # for the plot of tasks done over time
        row["completed_at"] = sorted(entry["end"] for entry in result.schedule)
    return row


def simulate_markdown(result: dict) -> str:
    """``simulate.md``: the three tables."""
    lines = ["# socm simulate bench", "", f"Plan: {result['plan']} (seed {result['seed']})."]
    fewest = min((row["instances"] for row in result["static"]), default=FULL.instances)
    if fewest < FULL.instances:
        lines += ["", f"**{fewest} instances per size are too few to rank the allocators**: "
                      "this run checks that the bench works; the full bench (without "
                      f"`--quick`) runs {FULL.instances} a size."]
    lines += ["", "## Static instances: gap to the MILP optimum", "",
             "Gap = makespan / MILP makespan - 1, over seeded instances of the Sadcher "
             "benchmark's kind.", "",
             "| tasks/robots/skills | allocator | gap mean | gap max | at the optimum | "
             "compute p50 | compute max |", "|---|---|---|---|---|---|---|"]
    for row in result["static"]:
        proven = (f" (proven optimal: {row['proven']} of {row['instances']})"
                  if "proven" in row else "")
        lines.append(f"| {row['size']} | `{row['allocator']}` | {row['gap_mean']:.1%} | "
                     f"{row['gap_max']:.1%} | {row['at_optimum']} of {row['instances']}"
                     f"{proven} | {_seconds(row['compute_p50'])} | "
                     f"{_seconds(row['compute_max'])} |")
    d = result["dynamic"]
    failures = ", ".join(f"{name} at {at:,.0f} s" for at, name in d["failures"])
    lines += ["", "## A mission over time", "",
              f"{d['tasks']} tasks arriving as a Poisson stream of {d['rate']} a second, "
              f"{d['robots']} robots, {d['skills']} skills; failures: {failures or 'none'}.",
              "", *_mission_table(d["runs"], reassign=True),
              "", "## Scale", "",
              f"{result['scale']['robots']:,} robots, {result['scale']['tasks']:,} tasks "
              f"arriving at {result['scale']['rate']} a second; the run's wall time "
              "includes training the map.", "", *_mission_table(result["scale"]["runs"]), ""]
    return "\n".join(lines)


def _mission_table(runs: list[dict], reassign: bool = False) -> list[str]:
    lines = ["| allocator | completed | failed | lost | wait mean | wait p95 | makespan | "
             + ("reassigned after | " if reassign else "")
             + "compute per decision | run |",
             "|---|---|---|---|---|---|---|" + ("---|" if reassign else "") + "---|---|"]
    for row in runs:
        after = ", ".join(f"{s:,.0f} s" if s >= 1 else f"{s:.2g} s"
                          for s in row["reassign_seconds"]) or "-"
        lines.append(f"| `{row['allocator']}` | {row['completed']:,} | {row['failed']:,} | "
                     f"{row['lost']} | {row['wait_mean']:,.0f} s | {row['wait_p95']:,.0f} s | "
                     f"{row['makespan']:,.0f} s | " + (f"{after} | " if reassign else "")
                     + f"{_seconds(row['compute_per_decision'])} | "
                     f"{row['wall_seconds']:.1f} s |")
    return lines


def _seconds(s: float) -> str:
    return f"{s * 1e3:.2g} ms" if s < 0.1 else f"{s:.2f} s"


def write_simulate_bench(result: dict, out_dir) -> list[Path]:
    """Write simulate.md, simulate.json and the plots (``socm.plots.FIGURES.simulate_bench``:
    simulate_static.png, simulate_dynamic.png) into ``out_dir``; all or nothing. Returns
    the files written."""
    import json

    from ..plots import FIGURES, write_report

    return write_report({"simulate.md": simulate_markdown(result),
                         "simulate.json": json.dumps(result, indent=1, allow_nan=False) + "\n"},
                        FIGURES.simulate_bench, result, out_dir)
