"""A mission: robots, tasks and places (a travel-time matrix, or coordinates and a
speed), failures, arrivals and batteries. Missions are values: each ``failing``,
``arriving`` or ``charging`` returns a new one."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..core.errors import InputError
from ..fleet.dispatch import travel_time, travel_times
from ..io.mrta import MAX_VALUE, MRTAInstance

__all__ = ["Battery", "Mission", "SimRobot", "SimTask"]


@dataclass(frozen=True)
class SimRobot:
    name: str
    capabilities: dict[str, float]
    place: int = 0


@dataclass(frozen=True)
class SimTask:
    id: str
    place: int
    duration: float
    requires: dict[str, float]
    arrival: float = 0.0
    after: tuple[str, ...] = ()


@dataclass(frozen=True)
class Battery:
    """Every robot's battery, as shares of a full charge: travelling drains
    ``distance / range``, working ``seconds / work``, and charging from empty to
    full takes ``charge`` seconds at the charger (place ``charger``).

    The return-to-charge rule: a robot sets out for a task only with the charge to
    get there, do it and reach the charger afterwards, or else it charges first
    (a detour its allocator did not plan); after a task, a robot below
    ``reserve`` goes to charge, and is not free until full.
    """

    range: float
    work: float
    charge: float
    reserve: float = 0.2
    charger: int = 0

    def __post_init__(self):
        for name, low, high in (("range", 1e-6, MAX_VALUE), ("work", 1e-6, MAX_VALUE),
                                ("charge", 0.0, MAX_VALUE), ("reserve", 0.0, 0.999)):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, int | float)
                                               and low <= value <= high):
                raise InputError(f"a battery's {name} is a number from {low:g} to {high:g}, "
                                 f"got {value!r}", ("battery", name), code="out_of_range")


@dataclass(frozen=True, eq=False)
class Mission:
    """Robots, tasks and places. Travel between places ``a`` and ``b`` takes
    ``travel[a, b]`` seconds, or, without it, the distance between ``coords`` over
    ``speed`` (coordinates also place the map of routes; with a matrix, the
    distance travelled is its time times ``speed``).
    ``end``: the place every robot returns to at the end (the makespan is the last
    return), or ``None`` (the makespan is the last task's end)."""

    robots: tuple[SimRobot, ...]
    tasks: tuple[SimTask, ...]
    features: tuple[str, ...]
    travel: np.ndarray | None = None
    coords: np.ndarray | None = None
    speed: float = 1.0
    end: int | None = None
    failures: tuple[tuple[float, str], ...] = ()  # (time, robot): it stops for good
    battery: Battery | None = None
    instance: MRTAInstance | None = field(default=None, repr=False)

    def travel_time(self, a: int, b: int) -> float:
        if self.travel is not None:
            return float(self.travel[a, b])
        assert self.coords is not None
        return travel_time(self.coords, self.speed, a, b)

    def travel_times(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Travel times from each place of ``a`` (rows) to each of ``b`` (columns)."""
        if self.travel is not None:
            out: np.ndarray = self.travel[np.ix_(a, b)]
            return out
        assert self.coords is not None
        return travel_times(self.coords, self.speed, a, b)

    def failing(self, failures) -> Mission:
        """The same mission with robots failing: ``(time, robot)`` pairs."""
        names = {r.name for r in self.robots}
        checked = []
        for i, (at, name) in enumerate(failures):
            if name not in names:
                raise InputError(f"no robot {name!r} to fail", ("failures", i),
                                 code="not_found")
            if not (isinstance(at, int | float) and 0 <= at < math.inf):
                raise InputError(f"a failure's time is a number >= 0, got {at!r}",
                                 ("failures", i), code="out_of_range")
            checked.append((float(at), name))
        return replace(self, failures=tuple(sorted(checked)))

    def failing_at_rate(self, rate: float, seed: int = 0) -> Mission:
        """The same mission with each robot failing once, after an exponential time of
        mean ``1 / rate`` seconds (drawn with ``seed``; failures after the mission's
        end change nothing)."""
        _check_rate(rate, "a failure rate", "fail_rate")
        times = np.random.default_rng([seed, 2]).exponential(1.0 / rate, len(self.robots))
        return self.failing([*self.failures,
                             *zip(times.tolist(), (r.name for r in self.robots), strict=True)])

    def arriving(self, arrivals) -> Mission:
        """The same mission with the tasks arriving at ``arrivals`` (seconds, one per
        task in order)."""
        arrivals = list(arrivals)
        if len(arrivals) != len(self.tasks):
            raise InputError(f"{len(arrivals)} arrival times for {len(self.tasks)} tasks",
                             ("arrivals",), code="invalid_input")
        for i, at in enumerate(arrivals):
            if isinstance(at, bool) or not (isinstance(at, int | float) and 0 <= at < math.inf):
                raise InputError(f"an arrival time is a number >= 0, got {at!r}",
                                 ("arrivals", i), code="out_of_range")
        return replace(self, tasks=tuple(replace(t, arrival=float(at))
                                         for t, at in zip(self.tasks, arrivals, strict=True)))

    def arriving_at_rate(self, rate: float, seed: int = 0) -> Mission:
        """The same mission with its tasks arriving in order as a Poisson stream of
        ``rate`` a second (drawn with ``seed``)."""
        _check_rate(rate, "an arrival rate", "rate")
        gaps = np.random.default_rng([seed, 3]).exponential(1.0 / rate, len(self.tasks))
        return self.arriving(np.cumsum(gaps).tolist())

    def charging(self, battery: Battery | None) -> Mission:
        """The same mission with every robot on ``battery``."""
        if battery is not None and battery.charger not in range(self._places()):
            raise InputError(f"the charger is at place {battery.charger!r}, which the "
                             f"mission has not", ("battery", "charger"), code="out_of_range")
        return replace(self, battery=battery)

    def _places(self) -> int:
        places = self.travel if self.travel is not None else self.coords
        assert places is not None
        return len(places)

    @classmethod
    def from_instance(cls, instance: MRTAInstance) -> Mission:
        """A static MRTA instance: every robot at the start depot, every task there at
        time 0, the end depot to return to."""
        skills = instance.skills
        robots = tuple(SimRobot(name, {skills[s]: 1.0 for s in np.flatnonzero(row)})
                       for name, row in zip(instance.robots, instance.Q, strict=True))
        n = instance.n_tasks
        before: dict[int, list[str]] = {t: [] for t in range(1, n + 1)}
        for a, b in instance.precedence:
            before[b].append(f"task_{a}")
        tasks = tuple(SimTask(f"task_{t}", t, float(instance.T_e[t]),
                              {skills[s]: 1.0 for s in np.flatnonzero(instance.R[t])},
                              after=tuple(before[t])) for t in range(1, n + 1))
        return cls(robots, tasks, tuple(skills), travel=instance.T_t,
                   coords=instance.locations, end=n + 1, instance=instance)


def _check_rate(rate, what: str, key: str) -> None:
    if isinstance(rate, bool) or not (isinstance(rate, int | float) and 0 < rate < math.inf):
        raise InputError(f"{what} is a number > 0, got {rate!r}", (key,), code="out_of_range")
