"""``socm reproduce`` and ``socm bench``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.progress import BarColumn, Progress, TaskID, TextColumn
from rich.table import Table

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
        tasks: dict[str, TaskID] = {}

        def advance(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=total)
            bar.update(tasks[stage], completed=done)

        result = run_bench(plan, quick, progress=advance)
    written = write_bench(result, out_dir)
    if as_json:
        print_json(result)
    else:
        sys.stdout.write(bench_markdown(result))
        *names, last = (p.name for p in written)
        out.print(f"wrote {', '.join(names)} and {last} to {out_dir}/")
