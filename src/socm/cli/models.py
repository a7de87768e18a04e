"""``socm train``, ``socm allocate``, ``socm show`` and ``socm dispatch``."""

from __future__ import annotations

import time
from enum import StrEnum
from pathlib import Path
from typing import Annotated, TypedDict

import typer
from rich.table import Table

from ..core.contextual import DOMAIN_MODES, DomainMode
from ..core.ensemble import Ensemble
from ..core.errors import InputError
from ..core.model import SOCM
from ..core.som import ALGORITHMS
from ..io import atomic_path, check_output_path, load_fleet, load_model, load_scenario, load_tasks
from ._common import (
    CueOpt,
    JsonOpt,
    MaxTeamOpt,
    Method,
    MethodOpt,
    Policy,
    PolicyOpt,
    RequiresOpt,
    RobotsOpt,
    SymbolOpt,
    TaskOpt,
    app,
    at_option,
    constrained,
    err,
    model_path,
    out,
    print_json,
    print_pairs,
    progress_bar,
    query_of,
    same_choices,
    weights_text,
)

# Training below this many weight updates (iterations x units x dims) is too quick
# for a progress bar to help.
_PROGRESS_WORK = 50_000_000

#: Largest lattice ``show`` draws: a 100 x 100 map takes about 6 s, time grows with units.
MAX_SHOW_UNITS = 40_000


class Domains(StrEnum):
    unit = "unit"
    task = "task"


class Algorithm(StrEnum):
    online = "online"
    batch = "batch"


same_choices(Domains, DOMAIN_MODES)
same_choices(Algorithm, ALGORITHMS)


class _MapParams(TypedDict):
    """What ``train`` passes on to a map (or to each map of an ensemble)."""

    rows: int | None
    cols: int | None
    iterations: int
    sigma0: float
    eta0: float
    domains: DomainMode
    algorithm: str


def _load(model_file: Path, robots: Path | None):
    """The model file, given the fleet of ``--robots`` when there is one."""
    model = load_model(model_file)
    if robots is not None:
        model = model.with_robots(load_fleet(robots, model.scenario_.feature_names))
    return model


@app.command("train")
def train_cmd(
    scenario: Annotated[str, typer.Argument(help="Scenario file or built-in name.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Model file to write (.npz).")],
    seed: Annotated[int, typer.Option(min=0, help="Seed of the map's random generator.")] = 0,
    iterations: Annotated[int, typer.Option(
        callback=constrained(SOCM, "iterations"), help="N: online iterations, or batch "
                                                       "epochs.")] = 2000,
    sigma0: Annotated[float, typer.Option(
        callback=constrained(SOCM, "sigma0"), help="Initial neighbourhood radius (> 1).")
                      ] = 5.0,
    eta0: Annotated[float, typer.Option(
        callback=constrained(SOCM, "eta0"), help="Initial learning rate, in (0, 1].")] = 0.1,
    rows: Annotated[int | None, typer.Option(callback=constrained(SOCM, "rows"),
                                             help="Lattice rows (default: eq. 1).")] = None,
    cols: Annotated[int | None, typer.Option(callback=constrained(SOCM, "cols"),
                                             help="Lattice columns.")] = None,
    domains: Annotated[Domains, typer.Option(help="How units are handed to robots.")
                       ] = Domains.unit,
    algorithm: Annotated[Algorithm, typer.Option(
        help="Training rule: online updates (the paper's) or Kohonen's batch map.")
                         ] = Algorithm.online,
    ensemble: Annotated[int | None, typer.Option(
        callback=constrained(Ensemble, "n_maps"),
        help="Train K maps that allocate by consensus.")] = None,
    bootstrap: Annotated[bool, typer.Option(
        "--bootstrap", help="With --ensemble: each map on a bootstrap resample of the tasks."
    )] = False,
    keep: Annotated[int | None, typer.Option(
        callback=constrained(Ensemble, "keep"),
        help="With --ensemble: keep the best maps by QE and TE.")] = None,
    scheduler: Annotated[str | None, typer.Option(
        help="With --ensemble: train on the Dask cluster at this address.")] = None,
    jobs: Annotated[int | None, typer.Option(
        callback=constrained(Ensemble, "n_jobs"),
        help="With --ensemble: threads here.  [default: 2]")] = None,
) -> None:
    """Train a map (or an ensemble of maps) on a scenario and save the model."""
    model_path(output)
    if (rows is None) != (cols is None):
        raise InputError("give both --rows and --cols, or neither")
    if ensemble is None and (bootstrap or keep is not None or scheduler is not None
                             or jobs is not None):
        raise InputError("--bootstrap, --keep, --scheduler and --jobs go with --ensemble K")
    if ensemble is not None and keep is not None and keep > ensemble:
        raise InputError(f"--keep {keep} is more than --ensemble {ensemble}")
    scn = load_scenario(scenario)
    params = _MapParams(rows=rows, cols=cols, iterations=iterations, sigma0=sigma0, eta0=eta0,
                        domains=domains.value, algorithm=algorithm.value)
    if ensemble is not None:
        _train_ensemble(scn, output, seed, params, ensemble, bootstrap, keep, scheduler,
                        2 if jobs is None else jobs)
        return
    model = SOCM(**params, random_state=seed)
    som = model.make_map(scn)
    assert som.rows is not None and som.cols is not None  # make_map sizes an unset lattice
    dim = len(scn.tasks) + len(scn.features)
    per_step = len(scn.tasks) if algorithm is Algorithm.batch else 1  # inputs per iteration
    work = iterations * per_step * (som.rows * som.cols) * dim
    bar, advance = progress_bar("training", work >= _PROGRESS_WORK and err.is_terminal)
    start = time.perf_counter()
    with bar:
        model.fit(scn, progress=advance)
    seconds = time.perf_counter() - start
    model.save(output)
    print_pairs(f"trained '{scn.name}' -> {output}", [
        ("lattice", "{} x {}".format(*model.lattice_shape)),
        ("algorithm", algorithm.value),
        ("iterations", str(iterations)),
        ("sigma0 / eta0", f"{sigma0} / {eta0}"),
        ("seed", str(seed)),
        ("domains", domains.value),
        ("quantization error", f"{model.quantization_error():.4f}"),
        ("topographic error", f"{model.topographic_error():.4f}"),
        ("training time", f"{seconds * 1e3:.1f} ms (with loading the compiled code)"),
    ])


def _train_ensemble(scn, output: Path, seed: int, params: _MapParams, n_maps: int,
                    bootstrap: bool, keep: int | None, scheduler: str | None,
                    jobs: int) -> None:
    start = time.perf_counter()
    model = Ensemble(n_maps, bootstrap=bootstrap, keep=keep, random_state=seed, n_jobs=jobs,
                     scheduler=scheduler, **params).fit(scn)
    seconds = time.perf_counter() - start
    model.save(output)
    members = model.members
    qe = [m.quantization_error() for m in members]
    te = [m.topographic_error() for m in members]
    kept = (f"{len(members)} kept of {n_maps} trained" if keep is not None
            else f"{n_maps} trained")
    print_pairs(f"trained an ensemble on '{scn.name}' -> {output}", [
        ("maps", kept + (" (bootstrap)" if bootstrap else "")),
        ("lattice", "{} x {}".format(*members[0].lattice_shape)),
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
    cue: CueOpt = None,
    method: MethodOpt = Method.associative,
    policy: PolicyOpt = Policy.allocate,
    max_team: MaxTeamOpt = None,
    robots: RobotsOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Allocate a task, a bare symbol, a list of requirements or a cue to a robot (or a team)."""
    query = query_of(task, symbol, requires, cue)
    if max_team is not None and policy is not Policy.coalition:
        raise InputError("--max-team goes with --policy coalition")
    model = _load(model_file, robots)  # a single map, or an ensemble that votes
    with at_option(query):
        a = model.allocate(query, method=method.value, policy=policy.value,
                           max_team=3 if max_team is None else max_team)
    if as_json:
        print_json(a.to_dict())
        return
    shown = weights_text(a.given) if query.task_id is None else query.task_id
    rows = [("robot", a.robot if a.robot is not None else "nobody"),
            ("method", a.method), ("policy", a.policy),
            ("team", ", ".join(a.team) or "nobody"),
            ("BMU (row, col)", str(a.bmu)),
            ("nearest task", a.nearest_task), ("distance", f"{a.distance:.4f}"),
            ("given", weights_text(a.given)), ("recalled", weights_text(a.recalled)),
            ("coverage", f"{a.coverage:.4f} (best-ranked robot)"),
            ("feasible", "yes" if a.feasible else "no: the robot lacks some requirements"
             + ("; the team covers them" if len(a.team) > 1 and not a.uncovered else "")),
            ("covered", ", ".join(a.covered) or "-"),
            ("missing", ", ".join(a.missing) or "-"),
            ("uncovered", ", ".join(a.uncovered) or "-")]
    if a.nobody_has:
        rows.append(("nobody has", ", ".join(a.nobody_has)))
    if a.candidates is not None:
        rows.insert(1, ("likely tasks", ", ".join(f"{c['task']} {c['probability']:.0%}"
                                                  for c in a.candidates[:5]) or "-"))
        rows.insert(2, ("confidence", f"{a.confidence:.0%} that {a.ranking[0]['robot']} is a "
                                      "best-coverage robot of the task meant"))
        rows.insert(rows.index(("recalled", weights_text(a.recalled))) + 1,
                    ("likely needs", weights_text(a.likely)))
    if a.maps is not None:
        rows.insert(1, ("consensus", f"{a.consensus:.0%} of {a.maps} maps" + "".join(
            f"; {alt['robot'] or 'nobody'} {alt['share']:.0%}" for alt in a.alternatives)))
    rows.append(("ranking", ", ".join(f"{r['robot']} (coverage {r['coverage']:.3f}, distance "
                                      f"{r['distance']:.3f})" for r in a.ranking)))
    print_pairs(f"allocation of {query.kind} {shown}", rows)


@app.command("show")
def show_cmd(
    model_file: Annotated[Path, typer.Argument(metavar="MODEL", help="A model file (.npz).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="PNG file to write.")],
    task: TaskOpt = None,
    symbol: SymbolOpt = None,
    requires: RequiresOpt = None,
    cue: CueOpt = None,
    method: Annotated[Method | None, typer.Option(
        help="With a query: how robots are ranked (as for allocate).  [default: associative]"
    )] = None,
    robots: RobotsOpt = None,
) -> None:
    """Draw the contextual map with the robot domains, and a query's BMU."""
    from .. import plots

    if output.suffix.lower() != ".png":
        raise typer.BadParameter(f"the figure is written as PNG; use a .png name, got "
                                 f"'{output}'", param_hint="'-o' / '--output'")
    check_output_path(output)
    given = any(v is not None for v in (task, symbol, requires, cue))
    if method is not None and not given:
        raise InputError("--method goes with a query (--task, --symbol, --requires or --cue)")
    query = query_of(task, symbol, requires, cue) if given else None
    loaded = _load(model_file, robots)
    members = loaded.members
    units = members[0].lattice_shape[0] * members[0].lattice_shape[1]
    if units > MAX_SHOW_UNITS:
        raise InputError(f"{model_file}: a {members[0].lattice_shape[0]} x "
                         f"{members[0].lattice_shape[1]} lattice is more than show draws "
                         f"({MAX_SHOW_UNITS:,} units, 200 x 200)", code="too_large")
    model = members[0]  # an ensemble: draw its first map
    title = f"{model.scenario_.name}: contextual map and robot domains"
    if len(members) > 1:
        title = f"{title} (map 1 of {len(members)})"
    bmu = recall = None
    if query is not None:
        with at_option(query):
            a = model.allocate(query, method=(method or Method.associative).value)
        rows, cols = model.lattice_shape
        owner = model.scenario_.robot_names[model.domains_[a.bmu[0] * cols + a.bmu[1]]]
        # The figure shows domains; the associative choice may be another robot: say both.
        choice = "" if a.robot == owner else f"; {a.method} choice: {a.robot}"
        bmu, title = a.bmu, f"{title}\nquery BMU {a.bmu} in {owner}'s domain{choice}"
        if a.candidates is not None:
            ids = model.scenario_.task_ids
            top = a.candidates[0]["probability"]  # frame the likely ones, not every 1%
            recall = {ids.index(c["task"]): c["probability"] for c in a.candidates
                      if c["probability"] >= 0.1 * top}
            strong = {f: w for f, w in a.recalled.items() if w >= 0.5}
            title += f"\nrecalled: {weights_text(strong)}"
    fig = plots.domains_figure(model, query_bmu=bmu, title=title, recall=recall)
    with atomic_path(output) as tmp:
        plots.save_figure(fig, tmp)
    out.print(f"wrote {output}")


@app.command("dispatch")
def dispatch_cmd(
    model_file: Annotated[Path, typer.Argument(metavar="MODEL", help="A model file (.npz).")],
    tasks_file: Annotated[Path, typer.Argument(
        metavar="TASKS", help="A tasks file (.yaml, .yml or .json): a list under 'tasks:' of "
                              "task ids, {symbol: ID}, {requires: [features]} and "
                              "{cue: [features]}.")],
    optimal: Annotated[bool, typer.Option(
        "--optimal", help="Assign by the Hungarian method, maximising the total coverage, "
                          "instead of in order.")] = False,
    method: MethodOpt = Method.associative,
    robots: RobotsOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Dispatch a list of tasks to the robots, one task per robot; the rest wait."""
    from ..core.dispatch import dispatch

    model = _load(model_file, robots)
    result = dispatch(model, load_tasks(tasks_file, model.scenario_), optimal=optimal,
                      method=method.value)
    if as_json:
        print_json(result.to_dict())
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
