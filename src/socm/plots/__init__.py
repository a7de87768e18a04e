"""Every figure socm draws, with matplotlib's object API, by subject:

- :mod:`socm.plots.lattice`: the paper's figures of the map (Figs. 2-8): feature
  map, quantization error, contextual map, robot domains with a query and a cue's
  recall;
- :mod:`socm.plots.missions`: the mission simulator's Gantt chart per robot and
  map of routes;
- :mod:`socm.plots.bench`: the benches' agreement, scaling, gaps to the optimum and
  tasks done over time;
- :mod:`socm.plots._common`: what they share: figures on the Agg canvas, the
  resolution, a layout fixed once, and :func:`save_figure`.

Every figure function builds and returns a fresh :class:`matplotlib.figure.Figure`
(no pyplot state); :func:`save_figure` writes it as a PNG, the same bytes for the
same figure.

:data:`FIGURES` lists every figure socm writes, by the command that writes it: the
file's name and how it is drawn from what that command has. The commands write
their figures through it (:func:`write_figures`); a new figure goes there.

This package loads matplotlib: ``import socm`` does not import it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Generic, NamedTuple, TypeVar

from ._common import DPI, save_figure
from .bench import agreement_figure, completion_figure, gaps_figure, scaling_figure
from .lattice import (
    PaperRun,
    border_segments,
    contextual_map_figure,
    domains_figure,
    feature_map_figure,
    qe_figure,
)
from .missions import MissionRun, Places, Schedule, gantt_figure, routes_figure

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "DPI",
    "FIGURES",
    "FigureWriter",
    "Figures",
    "MissionRun",
    "PaperRun",
    "Places",
    "Schedule",
    "agreement_figure",
    "border_segments",
    "completion_figure",
    "contextual_map_figure",
    "domains_figure",
    "feature_map_figure",
    "gaps_figure",
    "gantt_figure",
    "qe_figure",
    "routes_figure",
    "save_figure",
    "scaling_figure",
    "write_figures",
]

S = TypeVar("S")


@dataclass(frozen=True)
class FigureWriter(Generic[S]):
    """One figure socm writes: the file's name, and ``draw``, which makes the figure
    from what the command writing it has (``None``: nothing to draw from this one)."""

    file: str
    draw: Callable[[S], Figure | None]


class Figures(NamedTuple):
    """The figures of each command, in the order they are written. (``socm show``
    writes one :func:`domains_figure` to the file it is given, so has no entry.)"""

    reproduce: tuple[FigureWriter[PaperRun], ...]
    """``socm reproduce``: the paper's Figs. 2-8."""
    bench: tuple[FigureWriter[Mapping[str, Any]], ...]
    """``socm bench``, from ``bench.json``: ``spread`` and ``scaling``."""
    simulate: tuple[FigureWriter[MissionRun], ...]
    """``socm simulate -o``: a run of a mission."""
    simulate_bench: tuple[FigureWriter[Mapping[str, Any]], ...]
    """``socm simulate bench``, from ``simulate.json``: ``static`` and ``dynamic``."""


def write_figures(writers: Sequence[FigureWriter[S]], source: S,
                  directory: str | Path) -> list[Path]:
    """Draw each of ``writers``' figures from ``source`` and save it into ``directory``
    (e.g. ``write_figures(FIGURES.bench, result, out)``); the files written."""
    written = []
    for writer in writers:
        fig = writer.draw(source)
        if fig is not None:
            written.append(save_figure(fig, Path(directory) / writer.file))
    return written


def write_report(texts: Mapping[str, str], writers: Sequence[FigureWriter[S]], source: S,
                 out_dir: str | Path) -> list[Path]:
    """``texts`` (file name -> its text) and ``writers``' figures of ``source`` into
    ``out_dir``, all or nothing (a failure leaves what was there); the files written,
    in that order."""
    from ..io.outputs import staged_directory

    with staged_directory(out_dir) as staging:
        for name, text in texts.items():
            (staging / name).write_text(text, encoding="utf-8")
        figures = write_figures(writers, source, staging)
    return [Path(out_dir) / name for name in texts] + [Path(out_dir) / p.name for p in figures]


def _query_figure(name: str, number: int) -> Callable[[PaperRun], Figure]:
    """Fig. ``number``: the domains with the BMU of the paper's test ``name``."""

    def draw(run: PaperRun) -> Figure:
        test = next(t for t in run.tests if t["name"] == name)
        return domains_figure(run.model, query_bmu=tuple(test["bmu"]),
                              title=f"Fig. {number}: {run.captions[name]} -> {test['robot']}")

    return draw


#: Every figure socm writes, by the command that writes it.
FIGURES = Figures(
    reproduce=(
        FigureWriter("fig2a_feature_map_first_iteration.png", lambda run: feature_map_figure(
            run.first_bmus, run.model.lattice_shape, run.model.scenario_.task_ids,
            "Fig. 2a: feature map after 1 iteration")),
        FigureWriter("fig2b_feature_map_final.png", lambda run: feature_map_figure(
            run.model.task_bmus_, run.model.lattice_shape, run.model.scenario_.task_ids,
            f"Fig. 2b: feature map after {run.model.iterations} iterations")),
        FigureWriter("fig3_quantization_error.png", lambda run: qe_figure(
            run.model.map_.qe_history_, run.model.map_.qe_interval, run.model.iterations)),
        FigureWriter("fig4_contextual_map.png", lambda run: contextual_map_figure(
            run.model, title="Fig. 4: contextual map")),
        FigureWriter("fig5_robot_domains.png", lambda run: domains_figure(
            run.model, title="Fig. 5: nested robot domains")),
        FigureWriter("fig6_learned_door.png", _query_figure("learned", 6)),
        FigureWriter("fig7_symbol_only_stairs.png", _query_figure("symbol_only", 7)),
        FigureWriter("fig8_novel_task.png", _query_figure("novel", 8)),
    ),
    bench=(
        FigureWriter("agreement.png", lambda result: agreement_figure(result["spread"])),
        FigureWriter("scaling.png", lambda result: scaling_figure(result["scaling"])),
    ),
    simulate=(
        FigureWriter("gantt.png", lambda run: gantt_figure(
            run.result, [r.name for r in run.mission.robots])),
        FigureWriter("routes.png", lambda run: None if run.mission.coords is None
                     else routes_figure(run.mission, run.result)),
    ),
    simulate_bench=(
        FigureWriter("simulate_static.png", lambda result: gaps_figure(result["static"])),
        FigureWriter("simulate_dynamic.png",
                     lambda result: completion_figure(result["dynamic"])),
    ),
)
