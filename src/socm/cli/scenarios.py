"""``socm scenario``, ``socm validate`` and ``socm generate``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from ..core.encoding import capability_matrix, requirement_matrix
from ..core.scenario import BUILTIN
from ..io import atomic_path, check_output_path, load_scenario
from ..io.data import SUFFIXES
from ._common import app, out, share

#: Sizes past this are typing slips, not scenarios a machine here could hold.
MAX_GENERATED = 1_000_000


@app.command("scenario")
def scenario_cmd(source: Annotated[str, typer.Argument(
        help=f"A built-in scenario ({', '.join(BUILTIN)}) or a scenario file.")]) -> None:
    """Print a scenario as YAML, to copy and edit."""
    sys.stdout.write(load_scenario(source).to_yaml())


@app.command("validate")
def validate_cmd(source: Annotated[str, typer.Argument(help="A scenario file (or built-in "
                                                       "name).")]) -> None:
    """Check a scenario file and print a summary."""
    scn = load_scenario(source)
    groups = {g: sum(f.group == g for f in scn.features) for g in
              ("sensor", "actuator", "descriptor")}
    table = Table(title=f"{source}: scenario '{scn.name}' is valid")
    for col in ("", "count", "details"):
        table.add_column(col)
    table.add_row("features", str(len(scn.features)),
                  ", ".join(f"{n} {g}{'s' * (n != 1)}" for g, n in groups.items() if n))
    table.add_row("tasks", str(len(scn.tasks)), ", ".join(
        f"{t.id} ({len(t.requires)})" for t in scn.tasks))
    table.add_row("robots", str(len(scn.robots)), ", ".join(
        f"{r.name} ({len(r.capabilities)})" for r in scn.robots))
    weighted = any(w != 1.0 for t in scn.tasks for w in t.requires.values()) or any(
        w != 1.0 for r in scn.robots for w in r.capabilities.values())
    table.add_row("weights", "", "weighted" if weighted else "binary")
    out.print(table)


@app.command("generate")
def generate_cmd(
    output: Annotated[Path, typer.Option("-o", "--output", help="Scenario file to write "
                                         "(.yaml, .yml or .json).")],
    tasks: Annotated[int, typer.Option(min=1, max=MAX_GENERATED, help="Number of tasks.")],
    features: Annotated[int, typer.Option(min=1, max=MAX_GENERATED,
                                          help="Number of features.")],
    robots: Annotated[int, typer.Option(min=1, max=MAX_GENERATED, help="Number of robots.")],
    density: Annotated[float, typer.Option(
        callback=share, help="Probability that a task requires, or a robot has, a "
                             "feature.")] = 0.3,
    overlap: Annotated[float, typer.Option(
        callback=share,
        help="Probability that a robot's feature is copied from a pattern shared by all "
             "robots (0: independent, 1: identical).")] = 0.3,
    weighted: Annotated[bool, typer.Option("--weighted", help="Weights 0.10 to 1.00 instead "
                                                              "of 1.")] = False,
    seed: Annotated[int, typer.Option(min=0, help="Seed of the generator.")] = 0,
    name: Annotated[str | None, typer.Option(help="Scenario name (default: "
                                                  "generated-tT-fF-rR-sS).")] = None,
) -> None:
    """Generate a random scenario of any size and write it as YAML or JSON."""
    from ..io.generate import generate_scenario
    from ..research.baselines import coverage

    suffix = output.suffix.lower()
    if suffix not in SUFFIXES:
        raise typer.BadParameter(f"scenario files end in .yaml, .yml or .json, got '{output}'",
                                 param_hint="'-o' / '--output'")
    check_output_path(output)
    scn = generate_scenario(tasks, features, robots, density=density, overlap=overlap,
                            weighted=weighted, seed=seed, name=name)
    text = scn.to_json() + "\n" if suffix == ".json" else scn.to_yaml()
    with atomic_path(output) as tmp:
        tmp.write_text(text, encoding="utf-8")
    R, C = requirement_matrix(scn) > 0, capability_matrix(scn) > 0
    # Coverage of the presence patterns is exactly 1 when a robot has every required feature.
    doable = coverage(R, C).max(axis=1) == 1.0
    out.print(f"wrote {output}: {tasks} tasks, {features} features, {robots} robots; "
              f"{R.sum(axis=1).mean():.2f} requirements per task, "
              f"{C.sum(axis=1).mean():.2f} capabilities per robot (means); "
              f"{doable.mean():.1%} of tasks have a robot with every required feature")
