"""The ``socm`` command line: a thin layer over the library.

Exit codes: 0 success, 2 bad input or usage (one line on stderr), 1 an
unexpected failure (a bug: one line, and the traceback with ``SOCM_DEBUG=1``).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
import traceback
import warnings
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from .allocation import METHODS, POLICIES
from .contextual import DOMAIN_MODES
from .encoding import capability_matrix, requirement_matrix, task_inputs
from .errors import InputError
from .generate import generate_scenario
from .model import SOCM
from .modelfile import load_model
from .outputs import atomic_path, check_output_dir, check_output_path
from .scenario import BUILTIN, load_scenario
from .som import ALGORITHMS

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  rich_markup_mode=None,
                  help="Task allocation for heterogeneous robots with a Self-Organizing "
                       "Contextual Map.")
out = Console(highlight=False, soft_wrap=True, markup=False, emoji=False)
err = Console(stderr=True, highlight=False, soft_wrap=True, markup=False,
              emoji=False)

# Training below this many weight updates (iterations x units x dims) is too quick
# for a progress bar to help.
_PROGRESS_WORK = 50_000_000


def _progress(description: str, show: bool):
    """A rich progress bar (or nothing) and the callback that drives it."""
    if not show:
        return None, None
    bar = Progress(TextColumn("{task.description}"), BarColumn(),
                   TextColumn("{task.percentage:>3.0f}%"), TimeRemainingColumn(), console=err,
                   transient=True)
    task = bar.add_task(description, total=1)

    def advance(done: int, total: int) -> None:
        bar.update(task, completed=done, total=total)

    return bar, advance


def _parse_requires(text: str) -> dict[str, float]:
    """``"Fast, Aquatic"`` or ``"Fast=0.5, Aquatic"`` -> feature weights."""
    weights: dict[str, float] = {}
    for item in text.split(","):
        name, sep, value = item.partition("=")
        name = name.strip()
        if not name:
            raise InputError(f"--requires {text!r}: empty feature name (separate features "
                             "with commas)")
        if name in weights:
            raise InputError(f"--requires {text!r}: '{name}' is given twice")
        try:
            weights[name] = float(value) if sep else 1.0
        except ValueError:
            raise InputError(f"--requires: weight of '{name}' must be a number in (0, 1], "
                             f"got {value.strip()!r}") from None
    return weights


def _query(task: str | None, symbol: str | None, requires: str | None) -> dict:
    given = {k: v for k, v in (("task", task), ("symbol", symbol), ("requires", requires))
             if v is not None}
    if len(given) != 1:
        raise InputError("give exactly one of --task, --symbol or --requires")
    if requires is not None:
        given["requires"] = _parse_requires(requires)
    return given


def _model_path(path: Path) -> Path:
    if path.suffix != ".npz":
        raise typer.BadParameter(f"model files end in .npz, got '{path}'",
                                 param_hint="'-o' / '--output'")
    check_output_path(path)
    return path


def _choices(name: str, values: tuple[str, ...]) -> type[StrEnum]:
    """An option's choices as the Enum typer wants, from the library's own tuple."""
    return StrEnum(name, {v: v for v in values})


Domains = _choices("Domains", DOMAIN_MODES)


def _number(low: float, high: float = math.inf, *, open_low: bool = False):
    """An option callback for a finite number in [low, high] ((low, high] with
    ``open_low``): NaN and infinities are named as such, not as out of range."""
    interval = f"{'(' if open_low else '['}{low:g}, {high:g}]"

    def check(value: float) -> float:
        if not math.isfinite(value):
            raise typer.BadParameter(f"must be a finite number, got {value}")
        if value < low or (open_low and value == low) or value > high:
            raise typer.BadParameter(f"must be in {interval}, got {value:g}" if high < math.inf
                                     else f"must be greater than {low:g}, got {value:g}")
        return value

    return check


#: Sizes past these are typing slips, not runs this machine could hold.
MAX_ITERATIONS = 100_000_000
MAX_SIDE = 1_000
MAX_MAPS = 10_000
MAX_GENERATED = 1_000_000


TaskOpt = Annotated[str | None, typer.Option("--task", help="A learned task id (symbol + "
                                             "attributes).")]
SymbolOpt = Annotated[str | None, typer.Option("--symbol", help="A task id, symbol code only.")]
RequiresOpt = Annotated[str | None, typer.Option(
    "--requires", help='Comma-separated features, e.g. "Fast,Battery >3h,Aquatic"; '
                       '"Feature=0.5" gives a weight.')]


Method = _choices("Method", METHODS)
Policy = _choices("Policy", POLICIES)


MethodOpt = Annotated[Method, typer.Option(
    help="How robots are ranked: 'associative' (the stated requirements' coverage, then "
         "requirements recalled from the map) or 'domain' (the paper's: the owner of the "
         "BMU's domain).")]
PolicyOpt = Annotated[Policy, typer.Option(
    help="When the best robot lacks requirements: 'allocate' it anyway (the paper's), "
         "'refuse' (send nobody) or send the smallest 'coalition' that covers them.")]
MaxTeamOpt = Annotated[int | None, typer.Option(
    "--max-team", min=1, metavar="K",
    help="With --policy coalition: the largest team (k of kWTA), >= 1.  [default: 3]")]


def _weights_text(weights: dict[str, float]) -> str:
    """``{"Fast": 0.5, "Aquatic": 1.0}`` -> ``"Fast=0.5, Aquatic"``; ``"-"`` when empty."""
    return ", ".join(name if w == 1.0 else f"{name}={w:.3g}"
                     for name, w in weights.items()) or "-"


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
        callback=_number(0.0, 1.0), help="Probability that a task requires, or a robot has, a "
                                          "feature.")] = 0.3,
    overlap: Annotated[float, typer.Option(
        callback=_number(0.0, 1.0),
        help="Probability that a robot's feature is copied from a pattern shared by all "
             "robots (0: independent, 1: identical).")] = 0.3,
    weighted: Annotated[bool, typer.Option("--weighted", help="Weights 0.10 to 1.00 instead "
                                                              "of 1.")] = False,
    seed: Annotated[int, typer.Option(min=0, help="Seed of the generator.")] = 0,
    name: Annotated[str | None, typer.Option(help="Scenario name (default: "
                                                  "generated-tT-fF-rR-sS).")] = None,
) -> None:
    """Generate a random scenario of any size and write it as YAML or JSON."""
    from .baselines import coverage

    suffix = output.suffix.lower()
    if suffix not in (".yaml", ".yml", ".json"):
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


Algorithm = _choices("Algorithm", ALGORITHMS)


@app.command("train")
def train_cmd(
    scenario: Annotated[str, typer.Argument(help="Scenario file or built-in name.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Model file to write (.npz).")],
    seed: Annotated[int, typer.Option(min=0, help="Seed of the map's random generator.")] = 0,
    iterations: Annotated[int, typer.Option(
        min=1, max=MAX_ITERATIONS, help="N: online iterations, or batch epochs.")] = 2000,
    sigma0: Annotated[float, typer.Option(
        callback=_number(1.0, open_low=True), help="Initial neighbourhood radius (> 1).")
                      ] = 5.0,
    eta0: Annotated[float, typer.Option(
        callback=_number(0.0, 1.0, open_low=True), help="Initial learning rate, in (0, 1].")
                    ] = 0.1,
    rows: Annotated[int | None, typer.Option(min=1, max=MAX_SIDE,
                                             help="Lattice rows (default: eq. 1).")] = None,
    cols: Annotated[int | None, typer.Option(min=1, max=MAX_SIDE, help="Lattice columns.")
                    ] = None,
    domains: Annotated[Domains, typer.Option(help="How units are handed to robots.")
                       ] = Domains.unit,
    algorithm: Annotated[Algorithm, typer.Option(
        help="Training rule: online updates (the paper's) or Kohonen's batch map.")
                         ] = Algorithm.online,
    ensemble: Annotated[int | None, typer.Option(
        min=1, max=MAX_MAPS, help="Train K maps that allocate by consensus.")] = None,
    bootstrap: Annotated[bool, typer.Option(
        "--bootstrap", help="With --ensemble: each map on a bootstrap resample of the tasks."
    )] = False,
    keep: Annotated[int | None, typer.Option(
        min=1, help="With --ensemble: keep the best maps by QE and TE.")] = None,
    scheduler: Annotated[str | None, typer.Option(
        help="With --ensemble: train on the Dask cluster at this address.")] = None,
    jobs: Annotated[int | None, typer.Option(
        min=1, help="With --ensemble: threads here.  [default: 2]")] = None,
) -> None:
    """Train a map (or an ensemble of maps) on a scenario and save the model."""
    _model_path(output)
    if (rows is None) != (cols is None):
        raise InputError("give both --rows and --cols, or neither")
    if ensemble is None and (bootstrap or keep is not None or scheduler is not None
                             or jobs is not None):
        raise InputError("--bootstrap, --keep, --scheduler and --jobs go with --ensemble K")
    if ensemble is not None and keep is not None and keep > ensemble:
        raise InputError(f"--keep {keep} is more than --ensemble {ensemble}")
    scn = load_scenario(scenario)
    params = dict(rows=rows, cols=cols, iterations=iterations, sigma0=sigma0, eta0=eta0,
                  domains=domains.value, algorithm=algorithm.value)
    if ensemble is not None:
        _train_ensemble(scn, output, seed, params, ensemble, bootstrap, keep, scheduler,
                        2 if jobs is None else jobs)
        return
    model = SOCM(**params, random_state=seed)
    som = model.make_map(scn)
    dim = len(scn.tasks) + len(scn.features)
    per_step = len(scn.tasks) if algorithm is Algorithm.batch else 1  # inputs per iteration
    work = iterations * per_step * (som.rows * som.cols) * dim
    bar, advance = _progress("training", work >= _PROGRESS_WORK and err.is_terminal)
    start = time.perf_counter()
    if bar is None:
        model.fit(scn)
    else:
        with bar:
            model.fit(scn, progress=advance)
    seconds = time.perf_counter() - start
    model.save(output)
    X = task_inputs(scn)
    _print_pairs(f"trained '{scn.name}' -> {output}", [
        ("lattice", "{} x {}".format(*model.lattice_shape)),
        ("algorithm", algorithm.value),
        ("iterations", str(iterations)),
        ("sigma0 / eta0", f"{sigma0} / {eta0}"),
        ("seed", str(seed)),
        ("domains", domains.value),
        ("quantization error", f"{model.map_.quantization_error(X):.4f}"),
        ("topographic error", f"{model.map_.topographic_error(X):.4f}"),
        ("training time", f"{seconds * 1e3:.1f} ms (with loading the compiled code)"),
    ])


def _print_pairs(title: str, rows: list[tuple[str, str]]) -> None:
    """A two-column table of names and values, as ``train`` and ``allocate`` print."""
    table = Table(title=title)
    table.add_column("")
    table.add_column("value")
    for key, value in rows:
        table.add_row(key, value)
    out.print(table)


def _train_ensemble(scn, output: Path, seed: int, params: dict, n_maps: int, bootstrap: bool,
                    keep: int | None, scheduler: str | None, jobs: int) -> None:
    from .ensemble import Ensemble

    start = time.perf_counter()
    model = Ensemble(n_maps, bootstrap=bootstrap, keep=keep, random_state=seed, n_jobs=jobs,
                     scheduler=scheduler, **params).fit(scn)
    seconds = time.perf_counter() - start
    model.save(output)
    X = task_inputs(scn)
    qe = [m.map_.quantization_error(X) for m in model.members_]
    te = [m.map_.topographic_error(X) for m in model.members_]
    _print_pairs(f"trained an ensemble on '{scn.name}' -> {output}", [
        ("maps", f"{len(model.members_)} of {n_maps} trained" + (" (bootstrap)" if bootstrap
                                                                 else "")),
        ("lattice", "{} x {}".format(*model.members_[0].lattice_shape)),
        ("algorithm / iterations", f"{params['algorithm']} / {params['iterations']}"),
        ("seed", str(seed)),
        ("quantization error", f"{min(qe):.4f} .. {max(qe):.4f}"),
        ("topographic error", f"{min(te):.4f} .. {max(te):.4f}"),
        ("trained on", scheduler or f"{jobs} threads"),
        ("training time", f"{seconds * 1e3:.1f} ms (with loading the compiled code)"),
    ])


@app.command("allocate")
def allocate_cmd(
    model_file: Annotated[Path, typer.Argument(metavar="MODEL", help="A model file (.npz).")],
    task: TaskOpt = None,
    symbol: SymbolOpt = None,
    requires: RequiresOpt = None,
    method: MethodOpt = Method.associative,
    policy: PolicyOpt = Policy.allocate,
    max_team: MaxTeamOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Allocate a task, a bare symbol or a list of requirements to a robot (or a team)."""
    query = _query(task, symbol, requires)
    if max_team is not None and policy is not Policy.coalition:
        raise InputError("--max-team goes with --policy coalition")
    model = load_model(model_file)  # a single map, or an ensemble that votes
    result = model.allocate(**query, method=method.value, policy=policy.value,
                            max_team=3 if max_team is None else max_team)
    if as_json:
        sys.stdout.write(json.dumps(result.to_dict()) + "\n")
        return
    consensus = getattr(result, "confidence", None)
    a = result if consensus is None else result.allocation
    title = (f"allocation of {next(iter(query))} "
             f"{_weights_text(a.given) if requires else next(iter(query.values()))}")
    rows = [("robot", a.robot if a.robot is not None else "nobody"),
            ("method", a.method), ("policy", a.policy),
            ("team", ", ".join(a.team) or "nobody"),
            ("BMU (row, col)", str(a.bmu)),
            ("nearest task", a.nearest_task), ("distance", f"{a.distance:.4f}"),
            ("given", _weights_text(a.given)), ("recalled", _weights_text(a.recalled)),
            ("coverage", f"{a.coverage:.4f} (best-ranked robot)"),
            ("feasible", "yes" if a.feasible else "no: the robot lacks some requirements"
             + ("; the team covers them" if len(a.team) > 1 and not a.uncovered else "")),
            ("covered", ", ".join(a.covered) or "-"),
            ("missing", ", ".join(a.missing) or "-"),
            ("uncovered", ", ".join(a.uncovered) or "-")]
    if a.nobody_has:
        rows.append(("nobody has", ", ".join(a.nobody_has)))
    if consensus is not None:
        rows.insert(1, ("consensus", f"{consensus:.0%} of {result.maps} maps" + "".join(
            f"; {alt['robot'] or 'nobody'} {alt['share']:.0%}" for alt in result.alternatives)))
    rows.append(("ranking", ", ".join(f"{r['robot']} (coverage {r['coverage']:.3f}, distance "
                                      f"{r['distance']:.3f})" for r in a.ranking)))
    _print_pairs(title, rows)


@app.command("show")
def show_cmd(
    model_file: Annotated[Path, typer.Argument(metavar="MODEL", help="A model file (.npz).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="PNG file to write.")],
    task: TaskOpt = None,
    symbol: SymbolOpt = None,
    requires: RequiresOpt = None,
    method: Annotated[Method | None, typer.Option(
        help="With a query: how robots are ranked (as for allocate).  [default: associative]"
    )] = None,
) -> None:
    """Draw the contextual map with the robot domains, and a query's BMU."""
    from . import plotting

    if output.suffix.lower() != ".png":
        raise typer.BadParameter(f"the figure is written as PNG; use a .png name, got "
                                 f"'{output}'", param_hint="'-o' / '--output'")
    check_output_path(output)
    given = any(v is not None for v in (task, symbol, requires))
    if method is not None and not given:
        raise InputError("--method goes with a query (--task, --symbol or --requires)")
    query = _query(task, symbol, requires) if given else None
    model = load_model(model_file)
    title = f"{model.scenario_.name}: contextual map and robot domains"
    if hasattr(model, "members_"):  # an ensemble: draw its first map
        model, title = model.members_[0], f"{title} (map 1 of {len(model.members_)})"
    bmu = None
    if query is not None:
        a = model.allocate(**query, method=(method or Method.associative).value)
        bmu, title = a.bmu, f"{title}\nquery BMU {a.bmu} -> {a.robot} ({a.method})"
    fig = plotting.domains_figure(model, query_bmu=bmu, title=title)
    with atomic_path(output) as tmp:
        plotting.save_figure(fig, tmp)
    out.print(f"wrote {output}")


@app.command("dispatch")
def dispatch_cmd(
    model_file: Annotated[Path, typer.Argument(metavar="MODEL", help="A model file (.npz).")],
    tasks_file: Annotated[Path, typer.Argument(
        metavar="TASKS", help="A tasks file (.yaml, .yml or .json): a list under 'tasks:' of "
                              "task ids, {symbol: ID} and {requires: [features]}.")],
    optimal: Annotated[bool, typer.Option(
        "--optimal", help="Assign by the Hungarian method, maximising the total coverage, "
                          "instead of in order.")] = False,
    method: MethodOpt = Method.associative,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Dispatch a list of tasks to the robots, one task per robot; the rest wait."""
    from .dispatch import dispatch, load_tasks

    model = load_model(model_file)
    result = dispatch(model, load_tasks(tasks_file, model.scenario_), optimal=optimal,
                      method=method.value)
    if as_json:
        sys.stdout.write(json.dumps(result.to_dict()) + "\n")
        return
    rule = f"{'optimal total' if optimal else 'in order'}, {method.value} ranking"
    table = Table(title=f"dispatch of {tasks_file}: {len(result.assignments)} assigned, "
                        f"{len(result.waiting)} waiting ({rule})")
    for col in ("task", "robot", "coverage"):
        table.add_column(col)
    for a in result.assignments:
        table.add_row(a["task"], a["robot"], f"{a['coverage']:.3f}")
    table.add_section()
    table.add_row("total", "", f"{result.total_coverage:.3f}")
    out.print(table)
    if result.waiting:
        waiting = Table(title="waiting")
        for col in ("task", "for robot", "reason"):
            waiting.add_column(col)
        for w in result.waiting:
            waiting.add_row(w["task"], w["robot"] or "-", w["reason"])
        out.print(waiting)


@app.command("reproduce")
def reproduce_cmd(
    out_dir: Annotated[Path, typer.Option("--out", help="Directory for figures and reports.")
                       ] = Path("reproduction"),
    seed: Annotated[int, typer.Option(min=0, help="Seed of the reported run.")] = 0,
    seeds: Annotated[int, typer.Option(min=0, help="Seeds to retrain for the stability "
                                                   "counts (0: none).")] = 100,
) -> None:
    """Reproduce the paper's results: figures 2-8, report.md and report.json."""
    from .reproduce import run_reproduction, write_reproduction

    check_output_dir(out_dir)
    bar, advance = _progress(f"retraining {seeds} seeds", seeds > 0 and err.is_terminal)
    if bar is None:
        result = run_reproduction(seed=seed, seeds=seeds)
    else:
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
    out_dir: Annotated[Path, typer.Option("--out", help="Directory for bench.md, bench.json "
                                                        "and the plots.")] = Path("bench"),
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Evaluate the SOCM against direct, oracle, greedy and Hungarian allocation."""
    from .evaluation import FULL, QUICK, bench_markdown, run_bench, write_bench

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
        sys.stdout.write(json.dumps(result) + "\n")
    else:
        sys.stdout.write(bench_markdown(result))
        out.print(f"wrote bench.md, bench.json, agreement.png and scaling.png to {out_dir}/")


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    err.print(f"socm: warning: {message}")


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns (and, from the console script, exits with) the code."""
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        try:
            rv = app(args=argv, prog_name="socm", standalone_mode=False)
            return rv if isinstance(rv, int) else 0
        except typer.TyperException as exc:  # usage errors: bad option, missing argument
            if type(exc).__name__ == "NoArgsIsHelpError":  # bare `socm`: show the help
                out.print(exc.format_message())
                return 0
            ctx = getattr(exc, "ctx", None)
            where = ctx.command_path if ctx is not None else "socm"
            err.print(f"{where}: error: {' '.join(exc.format_message().split())}")
            return exc.exit_code
        except InputError as exc:
            err.print(f"socm: error: {exc}")
            return 2
        except typer.Abort:
            err.print("socm: aborted")
            return 130
        except MemoryError:
            err.print("socm: error: not enough memory for this run (fewer tasks or "
                      "iterations, or a smaller lattice, would fit)")
            return 2
        except Exception as exc:  # a bug, not bad input
            if os.environ.get("SOCM_DEBUG"):
                traceback.print_exc()
            err.print(f"socm: internal error: {exc.__class__.__name__}: {exc} (set "
                      "SOCM_DEBUG=1 for the traceback)")
            return 1
