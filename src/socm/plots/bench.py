"""The benches' figures: agreement with the oracle and time against size (``socm
bench``), the gaps to the optimum and tasks done over time (``socm simulate bench``).

Each draws a part of its bench's JSON; the typed dicts here name the keys it reads
(the rows have more).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Literal, TypedDict

import numpy as np

from ._common import freeze_layout, new_figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["Dynamic", "DynamicRun", "GapRow", "Scaling", "Spread", "agreement_figure",
           "completion_figure", "gaps_figure", "scaling_figure"]


class Spread(TypedDict, total=False):
    """A method's agreement over the scenarios: ``mean`` is ``None`` (and the rest
    absent) where the method cannot answer the kind."""

    mean: float | None
    min: float
    max: float


class Scaling(TypedDict):
    """``bench.json``'s ``scaling``: rows of seconds against ``tasks`` and
    ``features`` (``train_seconds``, ``allocate_seconds`` and the axis' value), and
    against lattice size: ``lattice`` (the side), ``inputs``, ``dim``,
    ``train_seconds`` and, when measured, ``minisom_train_seconds``."""

    tasks: Sequence[Mapping[str, float]]
    features: Sequence[Mapping[str, float]]
    lattice: Sequence[Mapping[str, float]]


class GapRow(TypedDict):
    """A row of ``simulate.json``'s ``static``: an allocator's gaps to the MILP
    optimum (shares, not percent) on instances of one size (``"tasks/robots/skills"``)."""

    size: str
    allocator: str
    gap_mean: float
    gap_max: float


class DynamicRun(TypedDict):
    """An allocator's run of the mission over time: when each task ended."""

    allocator: str
    completed_at: Sequence[float]
    wait_mean: float


class Dynamic(TypedDict):
    """``simulate.json``'s ``dynamic``: the mission with failures and its runs."""

    tasks: int
    robots: int
    rate: float
    failures: Sequence[tuple[float, str]]  # (time, robot); lists in the JSON
    runs: Sequence[DynamicRun]


def agreement_figure(spread: Mapping[str, Mapping[str, Spread]]) -> Figure:
    """Agreement with the oracle by query kind and method (``socm bench``).

    Parameters
    ----------
    spread : mapping
        ``{method: {kind: Spread}}`` as in the bench result (``spread``), for the
        kinds ``learned``, ``symbol_only`` and ``novel``; a kind a method cannot
        answer is written "n/a".
    """
    kinds = ("learned", "symbol_only", "novel")
    methods = list(spread)
    fig = new_figure((7.0, 4.0))
    ax = fig.add_subplot()
    width = 0.8 / len(methods)
    for j, method in enumerate(methods):
        for i, kind in enumerate(kinds):
            s = spread[method].get(kind)
            x = i + (j - (len(methods) - 1) / 2) * width
            if not s or s["mean"] is None:  # cannot answer: say so, not an empty bar
                label = ax.text(x, 0.02, "n/a", rotation=90, ha="center", va="bottom",
                                fontsize=7, color=f"C{j}")
                label.set_gid(f"na-{method}-{kind}")
                continue
            err = [[s["mean"] - s["min"]], [s["max"] - s["mean"]]]
            ax.bar(x, s["mean"], width, yerr=err, capsize=2, color=f"C{j}",
                   label=method if method not in ax.get_legend_handles_labels()[1] else None)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_xticks(range(len(kinds)), [k.replace("_", " ") for k in kinds])
    ax.set_ylabel("agreement with the oracle")
    ax.set_ylim(0, 1.05)
    ax.set_title("Which robot? Agreement with the best-coverage robot (min-max bars)")
    ax.grid(axis="y", alpha=0.3)
    return freeze_layout(fig)


def scaling_figure(scaling: Scaling) -> Figure:
    """Training and allocation time against tasks, features and lattice size (log axes;
    ``socm bench``)."""
    fig = new_figure((12.0, 4.0))
    axes = fig.subplots(1, 3)
    against: tuple[Literal["tasks", "features"], ...] = ("tasks", "features")
    for ax, axis in zip(axes[:2], against, strict=True):
        rows = scaling[axis]
        x = [r[axis] for r in rows]
        ax.loglog(x, [r["train_seconds"] for r in rows], "o-", label="train (s)")
        ax.loglog(x, [r["allocate_seconds"] for r in rows], "s-", label="allocate (s/query)")
        ax.set_xlabel(f"{axis} (lattice by eq. 1)")
        ax.set_ylabel("seconds")
        ax.set_title(f"SOCM time against {axis}")
    ax = axes[2]
    inputs = sorted({(r["inputs"], r["dim"]) for r in scaling["lattice"]})
    for k, (n, d) in enumerate(inputs):
        rows = [r for r in scaling["lattice"] if (r["inputs"], r["dim"]) == (n, d)]
        units = [r["lattice"] ** 2 for r in rows]
        ax.loglog(units, [r["train_seconds"] for r in rows], "o-", color=f"C{k}",
                  label=f"socm {n:,}x{d}")
        if all("minisom_train_seconds" in r for r in rows):
            ax.loglog(units, [r["minisom_train_seconds"] for r in rows], "x--", color=f"C{k}",
                      label=f"MiniSom {n:,}x{d}")
    ax.set_xlabel("lattice units")
    ax.set_ylabel("online training (s)")
    ax.set_title("Training against lattice size")
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    return freeze_layout(fig)


def gaps_figure(static: Sequence[GapRow]) -> Figure:
    """``socm simulate bench``: each allocator's mean gap to the MILP optimum per size
    (bars), its largest gap (a tick above)."""
    sizes = list(dict.fromkeys(row["size"] for row in static))
    names = [n for n in dict.fromkeys(row["allocator"] for row in static) if n != "milp"]
    fig = new_figure((7.0, 4.0))
    ax = fig.add_subplot()
    width = 0.8 / len(names)
    rows = {(row["size"], row["allocator"]): row for row in static}
    for j, name in enumerate(names):
        x = np.arange(len(sizes)) + (j - (len(names) - 1) / 2) * width
        mean = [100 * rows[s, name]["gap_mean"] for s in sizes]
        top = [100 * rows[s, name]["gap_max"] for s in sizes]
        ax.bar(x, mean, width, color=f"C{j}", label=name)
        ax.scatter(x, top, marker="_", s=80, color=f"C{j}")
    ax.set_xticks(range(len(sizes)), [f"{s} (tasks/robots/skills)" for s in sizes])
    ax.set_ylabel("makespan over the optimum (%)")
    ax.set_title("Static instances: mean gap to the MILP optimum (ticks: the largest)")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    return freeze_layout(fig)


def completion_figure(dynamic: Dynamic) -> Figure:
    """``socm simulate bench``: tasks done over time per allocator in the mission with
    failures (dashed lines: the failures)."""
    fig = new_figure((7.0, 4.0))
    ax = fig.add_subplot()
    for j, row in enumerate(dynamic["runs"]):
        ends = row["completed_at"]
        ax.step([0.0, *ends], np.arange(len(ends) + 1), where="post", color=f"C{j}",
                label=f"{row['allocator']} (wait mean {row['wait_mean']:,.0f} s)")
    for at, name in dynamic["failures"]:
        ax.axvline(at, color="0.3", linestyle="--", linewidth=0.8)
        ax.text(at, 0.98, f"{name} fails ", rotation=90, va="top", ha="right", fontsize=7,
                transform=ax.get_xaxis_transform())
    ax.set_xlabel("time (s)")
    ax.set_ylabel("tasks done")
    ax.set_title(f"{dynamic['tasks']} tasks arriving at {dynamic['rate']}/s, "
                 f"{dynamic['robots']} robots")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    return freeze_layout(fig)
