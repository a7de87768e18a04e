"""What every command shares: the consoles, progress bars, option types and checks.

The commands are thin: they parse options, call the library and render what
it returns. Option ranges of estimator parameters come from the estimators'
own constraint tables, so the command line and Python refuse the same values
with the same words.
"""

from __future__ import annotations

import json
import math
import sys
from contextlib import contextmanager, nullcontext
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from ..core.allocation import METHODS, POLICIES
from ..core.errors import InputError
from ..core.params import constraints_of, problem
from ..core.query import Query
from ..io.outputs import check_output_path

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  rich_markup_mode=None,
                  help="Task allocation for heterogeneous robots with a Self-Organizing "
                       "Contextual Map.")
out = Console(highlight=False, soft_wrap=True, markup=False, emoji=False)
err = Console(stderr=True, highlight=False, soft_wrap=True, markup=False, emoji=False)


def progress_bar(description: str, show: bool):
    """A rich progress bar and the callback that drives it; or, not shown, a context
    that does nothing and no callback."""
    if not show:
        return nullcontext(), None
    bar = Progress(TextColumn("{task.description}"), BarColumn(),
                   TextColumn("{task.percentage:>3.0f}%"), TimeRemainingColumn(), console=err,
                   transient=True)
    task = bar.add_task(description, total=1)

    def advance(done: int, total: int) -> None:
        bar.update(task, completed=done, total=total)

    return bar, advance


def constrained(owner: type, name: str):
    """An option callback that checks a value against ``owner``'s constraint table."""
    constraints = constraints_of(owner, name)

    def check(value):
        found = None if value is None else problem(value, constraints)
        if found is not None:
            raise typer.BadParameter(f"must be {found[1]}")
        return value

    return check


def share(value: float | None) -> float | None:
    """An option callback for a finite number in [0, 1] (or no value)."""
    if value is None:
        return None
    if not math.isfinite(value):
        raise typer.BadParameter(f"must be a finite number, got {value}")
    if not 0 <= value <= 1:
        raise typer.BadParameter(f"must be in [0, 1], got {value:g}")
    return value


@contextmanager
def at_option(query: Query | None):
    """Errors about ``query``'s names located at its option (``--task: unknown task``)."""
    try:
        yield
    except InputError as exc:
        if query is None or exc.loc[:1] != (query.kind,):
            raise
        raise type(exc)(exc.message, (f"--{query.kind}",), code=exc.code) from None


def query_of(task: str | None, symbol: str | None, requires: str | None,
             cue: str | None = None) -> Query:
    """The one query of ``--task``, ``--symbol``, ``--requires`` or ``--cue``."""
    given = {k: v for k, v in (("task", task), ("symbol", symbol), ("requires", requires),
                               ("cue", cue)) if v is not None}
    if len(given) != 1:
        raise InputError("give exactly one of --task, --symbol, --requires or --cue",
                         code="invalid_query")
    ((kind, text),) = given.items()
    return Query.from_text(kind, text)


def model_path(path: Path) -> Path:
    if path.suffix != ".npz":
        raise typer.BadParameter(f"model files end in .npz, got '{path}'",
                                 param_hint="'-o' / '--output'")
    check_output_path(path)
    return path


def print_json(obj) -> None:
    """One line of strict JSON on stdout (a NaN or an infinity would be a bug: refuse it)."""
    sys.stdout.write(json.dumps(obj, allow_nan=False) + "\n")


def weights_text(weights: dict[str, float]) -> str:
    """``{"Fast": 0.5, "Aquatic": 1.0}`` -> ``"Fast=0.5, Aquatic"``; ``"-"`` when empty."""
    return ", ".join(name if w == 1.0 else f"{name}={w:.3g}"
                     for name, w in weights.items()) or "-"


def print_pairs(title: str, rows: list[tuple[str, str]]) -> None:
    """A two-column table of names and values, as ``train`` and ``allocate`` print."""
    table = Table(title=title)
    table.add_column("")
    table.add_column("value")
    for key, value in rows:
        table.add_row(key, value)
    out.print(table)


# An option's choices as the Enum typer wants. Written out (a type checker cannot see the
# members of an Enum built at run time), each the library's own tuple: ``same_choices``
# and the tests hold them to it.


def same_choices(enum: type[StrEnum], values: tuple[str, ...]) -> None:
    """Refuse, at import, an option Enum that drifted from the library's tuple."""
    if tuple(enum) != values:
        raise RuntimeError(f"{enum.__name__}: choices {tuple(enum)} differ from {values}")


class Method(StrEnum):
    associative = "associative"
    domain = "domain"


class Policy(StrEnum):
    allocate = "allocate"
    refuse = "refuse"
    coalition = "coalition"


same_choices(Method, METHODS)
same_choices(Policy, POLICIES)

TaskOpt = Annotated[str | None, typer.Option("--task", help="A learned task id (symbol + "
                                             "attributes).")]
SymbolOpt = Annotated[str | None, typer.Option("--symbol", help="A task id, symbol code only.")]
RequiresOpt = Annotated[str | None, typer.Option(
    "--requires", help='The complete requirements of a (possibly novel) task, '
                       'comma-separated, e.g. "Fast,Battery >3h,Aquatic"; "Feature=0.5" '
                       'gives a weight.')]
CueOpt = Annotated[str | None, typer.Option(
    "--cue", help='Some of a task\'s requirements, for the model to complete: "Fast,Aquatic" '
                  '(weights as for --requires).')]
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
RobotsOpt = Annotated[Path | None, typer.Option(
    "--robots", metavar="FLEET",
    help="A fleet file (.yaml, .yml or .json, a list under 'robots:'): allocate to these "
         "robots instead of the model's, without retraining.")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON object.")]
