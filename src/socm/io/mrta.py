"""Multi-robot task allocation instances in the Sadcher benchmark's JSON format.

The format (Bichler et al., the Sadcher MRTA benchmark; its problem class is
Aswale et al. 2023, heterogeneous coalition formation and scheduling) holds
one problem per file:

- ``Q``: robots x skills, 0/1: which skills each robot has;
- ``R``: (tasks + 2) x skills, 0/1: which skills each task needs; row 0 is the
  start depot and the last row the end depot, both all zeros;
- ``T_e``: (tasks + 2) execution times (the depots' are 0);
- ``T_t``: (tasks + 2) x (tasks + 2) travel times between those locations;
- ``task_locations``: (tasks + 2) x 2 coordinates (optional here);
- ``precedence_constraints``: ``null`` or pairs ``[a, b]`` of task rows (1 to
  tasks): ``a`` must finish before ``b`` starts.

socm adds two optional keys, ``robots`` and ``skills`` (names); without them
robots and skills are named ``robot_0``, ``skill_0``, ... Every value is checked
as any other input is: one :class:`~socm.core.errors.InputError` naming the key
and the place.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core.errors import InputError, ScenarioError, describe_value
from ..core.names import clean_feature_name, clean_name
from .data import read_data
from .outputs import atomic_path

__all__ = ["MAX_ROBOTS", "MAX_SKILLS", "MAX_TASKS", "MAX_VALUE", "MRTAInstance", "read_arrivals",
           "read_instance", "write_instance"]

#: Bounds of an instance (and the 32 MiB bound of any file read); times and
#: coordinates are at most MAX_VALUE (a year is 3.2e7 seconds).
MAX_TASKS, MAX_ROBOTS, MAX_SKILLS = 5_000, 10_000, 1_000
MAX_VALUE = 1e12
_KEYS = ("Q", "R", "T_e", "T_t", "task_locations", "precedence_constraints", "robots",
         "skills")


@dataclass(frozen=True, eq=False)
class MRTAInstance:
    """A static problem: robots with skills, tasks needing skills at locations, travel
    and execution times, precedence. Location 0 is the start depot, location
    ``n_tasks + 1`` the end depot, tasks are 1 to ``n_tasks``."""

    Q: np.ndarray                 # (robots, skills) bool
    R: np.ndarray                 # (tasks + 2, skills) bool
    T_e: np.ndarray               # (tasks + 2,) float
    T_t: np.ndarray               # (tasks + 2, tasks + 2) float
    locations: np.ndarray | None  # (tasks + 2, 2) float
    precedence: tuple[tuple[int, int], ...]
    robots: tuple[str, ...]
    skills: tuple[str, ...]

    @property
    def n_tasks(self) -> int:
        return int(self.R.shape[0]) - 2

    @property
    def n_robots(self) -> int:
        return int(self.Q.shape[0])

    @classmethod
    def from_dict(cls, data: object) -> MRTAInstance:
        """Validate ``data`` (the parsed file) into an instance."""
        if not isinstance(data, dict):
            raise ScenarioError(f"an instance is a mapping of {', '.join(_KEYS[:6])}, got "
                                f"{type(data).__name__}", code="wrong_type")
        for key in data:
            if key not in _KEYS:
                raise ScenarioError(f"unknown key (an instance has {', '.join(_KEYS)})",
                                    (key,), code="unknown_field")
        for key in ("Q", "R", "T_e", "T_t"):
            if key not in data:
                raise ScenarioError("missing", (key,), code="missing_field")
        Q = _matrix(data["Q"], "Q", binary=True)
        R = _matrix(data["R"], "R", binary=True)
        robots, skills = Q.shape
        if not 1 <= robots <= MAX_ROBOTS or not 1 <= skills <= MAX_SKILLS:
            raise ScenarioError(f"{robots} robots x {skills} skills: 1 to {MAX_ROBOTS:,} "
                                f"robots and 1 to {MAX_SKILLS:,} skills", ("Q",),
                                code="out_of_range")
        places = R.shape[0]
        if R.shape[1] != skills:
            raise ScenarioError(f"{R.shape[1]} skills per row where Q has {skills}", ("R",),
                                code="invalid_input")
        if not 3 <= places <= MAX_TASKS + 2:
            raise ScenarioError(f"{places} rows: the two depots and 1 to {MAX_TASKS:,} tasks",
                                ("R",), code="out_of_range")
        for row in (0, places - 1):
            if R[row].any():
                raise ScenarioError("a depot requires no skill: its row must be all zeros",
                                    ("R", row), code="invalid_input")
        idle = np.flatnonzero(~R[1:-1].any(axis=1))
        if idle.size:
            raise ScenarioError("a task requires at least one skill", ("R", int(idle[0]) + 1),
                                code="empty")
        unheld = np.flatnonzero(R.any(axis=0) & ~Q.any(axis=0))
        if unheld.size:
            raise ScenarioError(f"no robot has skill {int(unheld[0])}, which task "
                                f"{int(np.flatnonzero(R[:, unheld[0]])[0])} requires",
                                ("Q",), code="invalid_input")
        T_e = _matrix(data["T_e"], "T_e", dims=1)
        T_t = _matrix(data["T_t"], "T_t")
        if T_e.shape != (places,):
            raise ScenarioError(f"{T_e.shape[0]} times for {places} locations", ("T_e",),
                                code="invalid_input")
        if T_t.shape != (places, places):
            raise ScenarioError(f"shape {T_t.shape[0]} x {T_t.shape[1]} for {places} "
                                "locations", ("T_t",), code="invalid_input")
        if T_e[0] != 0 or T_e[-1] != 0:
            raise ScenarioError("the depots take no time: their times must be 0", ("T_e",),
                                code="out_of_range")
        short = np.flatnonzero(T_e[1:-1] <= 0)
        if short.size:  # (a task of no duration could be "visited" in a loop of no time)
            raise ScenarioError("a task takes time: its execution time must be > 0",
                                ("T_e", int(short[0]) + 1), code="out_of_range")
        locations = None
        if data.get("task_locations") is not None:
            locations = _matrix(data["task_locations"], "task_locations", signed=True)
            if locations.shape != (places, 2):
                raise ScenarioError(f"{places} locations of [x, y] are needed",
                                    ("task_locations",), code="invalid_input")
        return cls(Q, R, T_e, T_t, locations,
                   _precedence(data.get("precedence_constraints"), places - 2),
                   _names(data.get("robots"), "robots", "robot", robots),
                   _names(data.get("skills"), "skills", "skill", skills))

    def to_dict(self) -> dict[str, Any]:
        """The instance in the file format (with its names)."""
        def plain(a: NDArray[Any]) -> Any:  # whole numbers as integers (all are below 2**53)
            return a.astype(int).tolist() if a.dtype == bool or np.all(a == np.round(a)) \
                else a.tolist()
        return {"Q": plain(self.Q), "R": plain(self.R), "T_e": plain(self.T_e),
                "T_t": plain(self.T_t),
                "task_locations": None if self.locations is None else plain(self.locations),
                "precedence_constraints": [list(p) for p in self.precedence] or None,
                "robots": list(self.robots), "skills": list(self.skills)}


def read_instance(path: str | Path) -> MRTAInstance:
    """Read and validate an instance file (JSON, or YAML of the same shape)."""
    path = Path(path)
    try:
        return MRTAInstance.from_dict(read_data(path, builtins=False))
    except InputError as exc:
        raise exc.located(str(path)) from None


def read_arrivals(path: str | Path, n_tasks: int) -> list[float]:
    """When each of an instance's tasks arrives (seconds), from a JSON or YAML file: a
    list of ``n_tasks`` times in task order, or a mapping of task names
    (``task_1`` ...) to times for some of them (the others arrive at 0)."""
    path = Path(path)
    try:
        data = read_data(path, builtins=False)
        names = [f"task_{t}" for t in range(1, n_tasks + 1)]
        if isinstance(data, dict):
            known = set(names)
            for key in data:
                if key not in known:
                    where = (key,) if isinstance(key, str) and key.isprintable() and \
                        len(key) <= 40 else ()
                    raise InputError(f"no task {describe_value(key)}: tasks are task_1 to "
                                     f"task_{n_tasks}", where, code="not_found")
            data = [data.get(name, 0) for name in names]
        elif not isinstance(data, list):
            raise InputError("arrivals are a list of times or a mapping of tasks to times",
                             code="wrong_type")
        elif len(data) != n_tasks:
            raise InputError(f"{len(data)} arrival times for {n_tasks} tasks",
                             code="invalid_input")
        for i, at in enumerate(data):
            if isinstance(at, bool) or not isinstance(at, int | float) or \
                    not 0 <= at <= MAX_VALUE:
                raise InputError(f"an arrival time is a number from 0 to {MAX_VALUE:g}, got "
                                 f"{describe_value(at)}", (names[i],), code="out_of_range")
        return [float(at) for at in data]
    except InputError as exc:
        raise exc.located(str(path)) from None


def write_instance(instance: MRTAInstance, path: str | Path) -> None:
    """Write ``instance`` as JSON, all or nothing."""
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(instance.to_dict(), separators=(",", ":")) + "\n",
                             encoding="utf-8")


def _matrix(value: Any, key: str, *, dims: int = 2, binary: bool = False,
            signed: bool = False) -> NDArray[Any]:
    """A rectangular array of finite numbers (0/1 with ``binary``; >= 0 unless
    ``signed``); never booleans, never strings."""
    rows = value if dims == 2 else [value]
    if not isinstance(value, list) or (dims == 2 and not all(isinstance(r, list) for r in rows)):
        raise ScenarioError(f"a {'list of lists' if dims == 2 else 'list'} of numbers",
                            (key,), code="wrong_type")
    width = len(rows[0]) if rows else 0
    for i, row in enumerate(rows):
        if len(row) != width:
            raise ScenarioError(f"rows of {width} numbers; this one has {len(row)}",
                                (key, i) if dims == 2 else (key,), code="invalid_input")
        for j, v in enumerate(row):
            if isinstance(v, bool) or not isinstance(v, int | float):
                where = (key, i, j) if dims == 2 else (key, j)
                raise ScenarioError(f"a number, got {type(v).__name__}", where,
                                    code="wrong_type")
    try:
        array = np.asarray(value, dtype=np.float64).reshape(len(rows), width) if dims == 2 \
            else np.asarray(value, dtype=np.float64)
    except OverflowError:  # an integer of hundreds of digits
        raise ScenarioError(f"a number past {MAX_VALUE:g}", (key,), code="out_of_range") from None
    bad = ~np.isfinite(array) | (np.abs(array) > MAX_VALUE) | (False if signed else array < 0)
    if binary:
        bad |= (array != 0) & (array != 1)
    if bad.any():
        at = tuple(int(i) for i in np.argwhere(bad)[0])
        rule = "0 or 1" if binary else f"a number of at most {MAX_VALUE:g}" + (
            "" if signed else ", >= 0")
        raise ScenarioError(f"must be {rule}", (key, *at), code="out_of_range")
    return array.astype(bool) if binary else array


def _precedence(value: Any, n_tasks: int) -> tuple[tuple[int, int], ...]:
    if value is None:
        return ()
    if not isinstance(value, list):
        raise ScenarioError("null or a list of [before, after] task pairs",
                            ("precedence_constraints",), code="wrong_type")
    pairs: list[tuple[int, int]] = []
    for i, pair in enumerate(value):
        ok = (isinstance(pair, list) and len(pair) == 2
              and all(isinstance(t, int) and not isinstance(t, bool) for t in pair))
        if not ok:
            raise ScenarioError("a pair [before, after] of task rows",
                                ("precedence_constraints", i), code="wrong_type")
        if not all(1 <= t <= n_tasks for t in pair) or pair[0] == pair[1]:
            raise ScenarioError(f"two different tasks among 1 to {n_tasks}",
                                ("precedence_constraints", i), code="out_of_range")
        pairs.append((pair[0], pair[1]))
    _acyclic(pairs, n_tasks)
    return tuple(dict.fromkeys(pairs))


def _acyclic(pairs: list[tuple[int, int]], n_tasks: int) -> None:
    """Kahn's algorithm: a cycle of precedence can never be scheduled."""
    after: dict[int, list[int]] = {t: [] for t in range(1, n_tasks + 1)}
    waiting = dict.fromkeys(after, 0)
    for a, b in set(pairs):
        after[a].append(b)
        waiting[b] += 1
    ready = [t for t, n in waiting.items() if n == 0]
    done = 0
    while ready:
        t = ready.pop()
        done += 1
        for b in after[t]:
            waiting[b] -= 1
            if waiting[b] == 0:
                ready.append(b)
    if done < n_tasks:
        stuck = min(t for t, n in waiting.items() if n > 0)
        raise ScenarioError(f"the precedence pairs form a cycle (task {stuck} is on one)",
                            ("precedence_constraints",), code="invalid_input")


def _names(value: Any, key: str, stem: str, count: int) -> tuple[str, ...]:
    if value is None:
        return tuple(f"{stem}_{i}" for i in range(count))
    if not isinstance(value, list) or len(value) != count:
        raise ScenarioError(f"a list of {count} names", (key,), code="wrong_type")
    if stem == "skill":  # skills are the socm planner's features: no ',' or '='
        names = tuple(clean_feature_name(name, (key, i)) for i, name in enumerate(value))
    else:
        names = tuple(clean_name(name, f"a {stem} name", (key, i))
                      for i, name in enumerate(value))
    if len(set(names)) < len(names):
        raise ScenarioError("names must differ", (key,), code="duplicate_name")
    return names
