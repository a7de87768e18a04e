"""``socm simulate``: a mission in simulated time, or the benchmark of every planner."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from ..core.errors import InputError
from ..io import check_output_dir
from ..planners import PLANNERS
from ._common import JsonOpt, app, err, out, print_json, progress_bar


@app.command("simulate")
def simulate_cmd(
    instance: Annotated[Path, typer.Argument(
        help="An MRTA instance: the Sadcher benchmark's JSON (Q, R, T_e, T_t, ...); or "
             "'bench' for the benchmark of every planner (bench/simulate.md).")],
    planner: Annotated[str, typer.Option(
        "--planner", "--allocator",
        help=f"One of {', '.join(PLANNERS)} (--allocator: the old name).")] = "socm",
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
    """Run a mission in simulated time with a planner: makespan, waits, travel."""
    from ..io.mrta import read_arrivals, read_instance
    from ..sim.simulate import Mission, require_static, simulate

    if str(instance) == "bench":
        given = [name for name, value in (("--planner", planner != "socm"),
                                          ("--rate", rate), ("--arrivals", arrivals),
                                          ("--fail", fail), ("--fail-rate", fail_rate),
                                          ("--battery", battery)) if value]
        if given:
            raise InputError("for one run, not the bench", (given[0],),
                             code="invalid_input")
        _simulate_bench(out_dir or Path("bench"), quick, seed, time_limit, as_json)
        return
    if planner not in PLANNERS:
        raise InputError(f"unknown planner {planner!r}: one of {', '.join(PLANNERS)}",
                         ("--planner",), code="invalid_choice")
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
    if not PLANNERS[planner].live:
        require_static(mission, ("--planner",))
    bar, advance = progress_bar(f"simulating {len(mission.tasks)} tasks", err.is_terminal)
    with bar:
        result = simulate(mission, planner, seed=seed, time_limit=time_limit,
                          progress=advance)
    if out_dir is not None:
        _write_run(mission, result, out_dir)
    if as_json:
        print_json(result.to_dict())
        return
    table = Table(title=f"{instance.name}: {len(mission.tasks)} tasks, "
                        f"{len(mission.robots)} robots, planner {planner}")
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
    """``RANGE,WORK,CHARGE[,RESERVE]`` as a :class:`~socm.sim.Battery`."""
    from ..sim.mission import Battery

    parts = text.split(",")
    try:
        if len(parts) not in (3, 4):
            raise ValueError
        values = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"{text[:40]!r}: RANGE,WORK,CHARGE[,RESERVE], e.g. 2000,600,300",
                         ("--battery",), code="wrong_type") from None
    try:
        range_, work, charge, *reserve = values
        return (Battery(range_, work, charge, reserve[0]) if reserve
                else Battery(range_, work, charge))
    except InputError as exc:
        raise exc.located("--battery") from None


def _simulate_bench(out_dir: Path, quick: bool, seed: int, time_limit: float,
                    as_json: bool) -> None:
    from ..sim.bench import (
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

    from ..plots import FIGURES, MissionRun, write_report

    run = {**result.to_dict(), "schedule": result.schedule}
    write_report({"run.json": json.dumps(run, indent=1, allow_nan=False) + "\n"},
                 FIGURES.simulate, MissionRun(mission, result), out_dir)
