"""``socm reproduce``, ``socm bench`` and ``socm simulate``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.progress import BarColumn, Progress, TextColumn
from rich.table import Table

from ..core.errors import InputError
from ..io import check_output_dir
from ._common import JsonOpt, app, err, out, print_json, progress_bar

#: More seeds than this is a typing slip (10,000 retrain in about a minute).
MAX_SEEDS = 10_000


@app.command("reproduce")
def reproduce_cmd(
    out_dir: Annotated[Path, typer.Option("-o", "--out", help="Directory for figures and reports.")
                       ] = Path("reproduction"),
    seed: Annotated[int, typer.Option(min=0, help="Seed of the reported run.")] = 0,
    seeds: Annotated[int, typer.Option(min=0, max=MAX_SEEDS,
                                       help="Seeds to retrain for the stability counts "
                                            "(0: none).")] = 100,
) -> None:
    """Reproduce the paper's results: figures 2-8, report.md and report.json."""
    from ..research.reproduce import run_reproduction, write_reproduction

    check_output_dir(out_dir)
    bar, advance = progress_bar(f"retraining {seeds} seeds", seeds > 0 and err.is_terminal)
    with bar:
        result = run_reproduction(seed=seed, seeds=seeds, progress=advance)
    written = write_reproduction(result, out_dir)
    table = Table(title=f"paper tests, seed {seed} (figures and reports in {out_dir})")
    for col in ("test", "robot", "paper", "nearest task", "paper", *(
            [f"paper's robot in {seeds} seeds"] if seeds else [])):
        table.add_column(col)
    for t in result.tests:
        extra = []
        if seeds:
            counts = result.stability[result.model.domains][t["name"]]["robot"]
            extra = [f"{counts.get(t['paper_robot'], 0)}/{seeds}"]
        table.add_row(t["name"], t["robot"], t["paper_robot"], t["nearest_task"],
                      t["paper_nearest_task"], *extra)
    out.print(table)
    out.print(f"wrote {len(written)} files to {out_dir}/")


@app.command("bench")
def bench_cmd(
    quick: Annotated[bool, typer.Option("--quick", help="A small run (under a minute).")
                     ] = False,
    out_dir: Annotated[Path, typer.Option("-o", "--out", help="Directory for bench.md, bench.json "
                                                        "and the plots.")] = Path("bench"),
    as_json: JsonOpt = False,
) -> None:
    """Evaluate the SOCM against direct, oracle, greedy and Hungarian allocation."""
    from ..research.bench import FULL, QUICK, bench_markdown, run_bench, write_bench

    check_output_dir(out_dir)
    plan = QUICK if quick else FULL
    if not as_json:
        out.print(f"bench: {plan.describe()}")
    with Progress(TextColumn("{task.description}"), BarColumn(),
                  TextColumn("{task.completed}/{task.total}"), console=err, transient=True,
                  disable=not err.is_terminal) as bar:
        tasks: dict[str, int] = {}

        def advance(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=total)
            bar.update(tasks[stage], completed=done)

        result = run_bench(plan, quick, progress=advance)
    write_bench(result, out_dir)
    if as_json:
        print_json(result)
    else:
        sys.stdout.write(bench_markdown(result))
        out.print(f"wrote bench.md, bench.json, agreement.png and scaling.png to {out_dir}/")


@app.command("simulate")
def simulate_cmd(
    instance: Annotated[Path, typer.Argument(
        help="An MRTA instance: the Sadcher benchmark's JSON (Q, R, T_e, T_t, ...); or "
             "'bench' for the benchmark of every allocator (bench/simulate.md).")],
    allocator: Annotated[str, typer.Option(help="socm, greedy, ssi, cbba or milp.")] = "socm",
    time_limit: Annotated[float, typer.Option(min=0.1, max=86_400.0,
                                              help="Seconds the MILP may take.")] = 60.0,
    seed: Annotated[int, typer.Option(min=0, help="Seed of the socm map and of the "
                                                  "arrivals and failures drawn.")] = 0,
    rate: Annotated[float | None, typer.Option(
        min=1e-9, max=1e6, help="Tasks arrive in order as a Poisson stream of RATE a "
                                "second (default: all at 0).")] = None,
    arrivals: Annotated[Path | None, typer.Option(
        help="A JSON or YAML file of arrival times: a list, one per task, or a mapping "
             "task_1: SECONDS, ...")] = None,
    fail: Annotated[list[str] | None, typer.Option(
        "--fail", help="ROBOT@SECONDS: the robot stops for good then; its task goes back "
                       "to the queue (repeatable).")] = None,
    fail_rate: Annotated[float | None, typer.Option(
        min=1e-12, max=1e6, help="Each robot fails once, after an exponential time of "
                                 "mean 1/FAIL_RATE seconds.")] = None,
    battery: Annotated[str | None, typer.Option(
        help="RANGE,WORK,CHARGE[,RESERVE]: the distance and the working seconds a full "
             "charge lasts, the seconds to charge from empty at the start depot, and the "
             "share below which a robot goes to charge after a task (0.2).")] = None,
    out_dir: Annotated[Path | None, typer.Option(
        "-o", "--out", help="Also write gantt.png (per robot), routes.png and run.json "
                            "here (the bench: simulate.md, simulate.json and plots, "
                            "default bench/).")] = None,
    quick: Annotated[bool, typer.Option("--quick", help="The bench: a small run.")] = False,
    as_json: JsonOpt = False,
) -> None:
    """Run a mission in simulated time with an allocator: makespan, waits, travel."""
    from ..io.mrta import read_arrivals, read_instance
    from ..research.allocators import ALLOCATORS, require_static
    from ..research.simulate import Mission, simulate

    if str(instance) == "bench":
        given = [name for name, value in (("--allocator", allocator != "socm"),
                                          ("--rate", rate), ("--arrivals", arrivals),
                                          ("--fail", fail), ("--fail-rate", fail_rate),
                                          ("--battery", battery)) if value]
        if given:
            raise InputError("for one run, not the bench", (given[0],),
                             code="invalid_input")
        _simulate_bench(out_dir or Path("bench"), quick, seed, time_limit, as_json)
        return
    if allocator not in ALLOCATORS:
        raise InputError(f"unknown allocator {allocator!r}: one of {', '.join(ALLOCATORS)}",
                         ("--allocator",), code="invalid_choice")
    if quick:
        raise InputError("for the bench, not one run", ("--quick",), code="invalid_input")
    if rate is not None and arrivals is not None:
        raise InputError("give --rate or --arrivals, not both", ("--arrivals",),
                         code="invalid_input")
    failures = []
    for i, item in enumerate(fail or []):
        name, _, at = item.rpartition("@")
        try:
            failures.append((float(at), name))
        except ValueError:
            raise InputError(f"{item!r}: ROBOT@SECONDS, e.g. robot_0@120", ("--fail", i),
                             code="wrong_type") from None
    charge = _battery(battery) if battery is not None else None
    if out_dir is not None:
        check_output_dir(out_dir)
    mission = Mission.from_instance(read_instance(instance))
    if arrivals is not None:
        mission = mission.arriving(read_arrivals(arrivals, len(mission.tasks)))
    elif rate is not None:
        mission = mission.arriving_at_rate(rate, seed)
    try:
        mission = mission.failing(failures)
    except InputError as exc:
        raise exc.located("--fail") from None
    if fail_rate is not None:
        mission = mission.failing_at_rate(fail_rate, seed)
    mission = mission.charging(charge)
    if allocator == "milp":
        require_static(mission, ("--allocator",))
    bar, advance = progress_bar(f"simulating {len(mission.tasks)} tasks", err.is_terminal)
    with bar:
        result = simulate(mission, allocator, seed=seed, time_limit=time_limit,
                          progress=advance)
    if out_dir is not None:
        _write_run(mission, result, out_dir)
    if as_json:
        print_json(result.to_dict())
        return
    table = Table(title=f"{instance.name}: {len(mission.tasks)} tasks, "
                        f"{len(mission.robots)} robots, allocator {allocator}")
    table.add_column("")
    table.add_column("")
    for key, value in result.to_dict().items():
        if key == "failures":
            times = ", ".join(f"{t:.4g} s" for t in value["reassign_seconds"]) or "-"
            table.add_row("reassigned after", times)
            table.add_row("lost to failures", str(value["lost"]))
            continue
        table.add_row(key.replace("_", " "), f"{value:.4g}" if isinstance(value, float)
                      else str(value))
    out.print(table)


def _battery(text: str):
    """``RANGE,WORK,CHARGE[,RESERVE]`` as a :class:`~socm.research.simulate.Battery`."""
    from ..research.simulate import Battery

    parts = text.split(",")
    try:
        if len(parts) not in (3, 4):
            raise ValueError
        values = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"{text[:40]!r}: RANGE,WORK,CHARGE[,RESERVE], e.g. 2000,600,300",
                         ("--battery",), code="wrong_type") from None
    try:
        return Battery(*values)
    except InputError as exc:
        raise exc.located("--battery") from None


def _simulate_bench(out_dir: Path, quick: bool, seed: int, time_limit: float,
                    as_json: bool) -> None:
    from ..research.simbench import (
        FULL,
        QUICK,
        run_simulate_bench,
        simulate_markdown,
        write_simulate_bench,
    )

    check_output_dir(out_dir)
    plan = QUICK if quick else FULL
    if not as_json:
        out.print(f"simulate bench: {plan.describe()}")
    bar, advance = progress_bar("runs", err.is_terminal)
    with bar:
        result = run_simulate_bench(plan, seed=seed, time_limit=time_limit, progress=advance)
    written = write_simulate_bench(result, out_dir)
    if as_json:
        print_json(result)
    else:
        sys.stdout.write(simulate_markdown(result))
        out.print(f"wrote {', '.join(p.name for p in written)} to {out_dir}/")


def _write_run(mission, result, out_dir: Path) -> None:
    """gantt.png, routes.png (when places have coordinates) and run.json, all or none."""
    import json

    from ..io import staged_directory
    from ..research.plotting import gantt_figure, routes_figure, save_figure

    with staged_directory(out_dir) as staging:
        save_figure(gantt_figure(result, [r.name for r in mission.robots]),
                    staging / "gantt.png")
        if mission.coords is not None:
            save_figure(routes_figure(mission, result), staging / "routes.png")
        run = {**result.to_dict(), "schedule": result.schedule}
        (staging / "run.json").write_text(json.dumps(run, indent=1, allow_nan=False) + "\n")
