"""The mission simulator's figures (``socm simulate -o``): the schedule per robot
(:func:`gantt_figure`) and the robots' routes (:func:`routes_figure`).

They read a run and its mission through the protocols here, :class:`Schedule` and
:class:`Places`, which :class:`socm.sim.simulate.Result` and
:class:`socm.sim.mission.Mission` satisfy: the simulator sits above the figures and
is not imported by them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import matplotlib

from ._common import freeze_layout, new_figure

if TYPE_CHECKING:
    import numpy as np
    from matplotlib.figure import Figure

__all__ = ["MissionRun", "Places", "Schedule", "gantt_figure", "routes_figure"]


class Schedule(Protocol):
    """What the figures read of a run (:class:`socm.sim.simulate.Result`)."""

    @property
    def allocator(self) -> str: ...

    @property
    def makespan(self) -> float: ...

    @property
    def completed(self) -> int:
        """Tasks done."""

    @property
    def down(self) -> Sequence[str]:
        """The robots that failed."""

    @property
    def schedule(self) -> Sequence[Mapping[str, Any]]:
        """Per task worked: ``task`` (its id, ``task_<number>``), ``robots`` (the names
        of those who worked it), ``start`` and ``end`` (seconds)."""


class Robot(Protocol):
    @property
    def name(self) -> str: ...

    @property
    def place(self) -> int:
        """Where it starts: a row of :attr:`Places.coords`."""


class Task(Protocol):
    @property
    def place(self) -> int: ...


class Places(Protocol):
    """What the figures read of a mission (:class:`socm.sim.mission.Mission`)."""

    @property
    def robots(self) -> Sequence[Robot]: ...

    @property
    def tasks(self) -> Sequence[Task]:
        """In the order of their ids' numbers: ``task_1`` first."""

    @property
    def coords(self) -> np.ndarray | None:
        """``(x, y)`` of every place, or ``None`` (travel times only)."""

    @property
    def end(self) -> int | None:
        """The place every robot returns to at the end, if any."""


class MissionRun(NamedTuple):
    """A mission and a run of it: what ``socm simulate -o`` draws from."""

    mission: Places
    result: Schedule


def gantt_figure(result: Schedule, robots: Sequence[str]) -> Figure:
    """A run's schedule, one row per robot of ``robots`` (names, top to bottom): a bar
    for each task it worked, coalitions in one colour across their members."""
    fig = new_figure((9, 0.9 + 0.35 * len(robots)))
    ax = fig.add_subplot()
    row = {name: i for i, name in enumerate(robots)}
    colours = matplotlib.colormaps["tab20"]
    for k, entry in enumerate(result.schedule):
        for name in entry["robots"]:
            ax.broken_barh([(entry["start"], entry["end"] - entry["start"])],
                           (row[name] - 0.4, 0.8), facecolors=colours(k % 20),
                           edgecolors="black", linewidth=0.4)
        if len(robots) <= 40:
            first = min(row[n] for n in entry["robots"])
            ax.text((entry["start"] + entry["end"]) / 2, first, entry["task"].removeprefix(
                "task_"), ha="center", va="center", fontsize=6)
    ax.set_yticks(range(len(robots)), robots if len(robots) <= 40 else [""] * len(robots))
    ax.invert_yaxis()
    ax.set_xlabel("time (s)")
    ax.set_title(f"{result.allocator}: makespan {result.makespan:.4g} s, "
                 f"{result.completed} tasks done")
    return freeze_layout(fig)


def routes_figure(mission: Places, result: Schedule) -> Figure:
    """Where the robots went (a mission with coordinates): each robot's tasks in the
    order it started them, from its first place."""
    xy = mission.coords
    if xy is None:
        raise ValueError("the routes are drawn on the places' coordinates, and the mission "
                         "has travel times only")
    fig = new_figure((6.5, 6.5))
    ax = fig.add_subplot()
    places = [t.place for t in mission.tasks]
    ax.scatter(xy[places, 0], xy[places, 1], s=12, c="0.4", zorder=2, label="tasks")
    colours = matplotlib.colormaps["tab10"]
    for i, robot in enumerate(mission.robots):
        stops = [robot.place] + [mission.tasks[int(e["task"].removeprefix("task_")) - 1].place
                                 for e in result.schedule if robot.name in e["robots"]]
        if mission.end is not None and robot.name not in result.down:
            stops.append(mission.end)  # (a robot that failed stays where it stopped)
        ax.plot(xy[stops, 0], xy[stops, 1], "-", color=colours(i % 10), linewidth=1,
                alpha=0.8, label=robot.name if len(mission.robots) <= 10 else None)
    x, y = xy[mission.robots[0].place]
    ax.scatter(x, y, marker="s", s=60, c="black", zorder=3, label="start")
    ax.set_aspect("equal")
    ax.set_title(f"{result.allocator}: routes")
    ax.legend(fontsize=7, loc="upper right")
    return freeze_layout(fig)
