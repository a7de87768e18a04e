"""Dispatch: a list of tasks to the robots of a fitted model, one task per robot.

The paper's setting is ND-SR-ST-IA (non-dependent tasks, single-robot tasks,
single-task robots, instantaneous allocation): a robot does one task at a
time. :func:`dispatch` takes the tasks in the order given and gives each the
best *free* robot in the model's ranking for it (:meth:`SOCM.rank_many`)
among its *suitable* robots, those with a weighted coverage > 0 of the task's
requirements. With ``optimal=True`` the robots are instead assigned by the
Hungarian method over the same coverages, maximising the total
(:func:`socm.baselines.hungarian`).

A task that gets no robot waits: for its best-ranked suitable robot when it
has one (all of them are busy), or with robot ``None`` when no robot has any
of its requirements.

A tasks file is YAML (``.yaml``/``.yml``) or JSON (``.json``)::

    tasks:
      - Door                                # a learned task id
      - {symbol: Stairs}                    # a task id, symbol code only
      - {requires: [Fast, Aquatic]}         # requirements: a list of features,
      - {requires: {Fast: 0.5, Arm: 1.0}}   # or a mapping feature -> weight in (0, 1]

``{task: ID}`` is accepted as the long form of a bare task id.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from .allocation import METHODS, coverage
from .baselines import hungarian, sequential
from .encoding import attribute_code, capability_matrix, task_index
from .errors import InputError, ScenarioError, check_choice, describe_value, suggest
from .model import SOCM

if TYPE_CHECKING:
    from .ensemble import Ensemble
from .scenario import (
    Name,
    Requirements,
    Scenario,
    first_problem,
    load_scenario,
    read_data,
)

__all__ = ["Dispatch", "dispatch", "load_tasks", "validate_tasks"]

ITEM_KINDS = ("task", "symbol", "requires")
_ITEM_FORMS = "a task id, {symbol: ID} or {requires: [features]}"
_NOBODY = "no robot has any of its requirements"


# -- the tasks file -------------------------------------------------------------------
class _Query(BaseModel):
    """One item of ``tasks:``: a task id, or a mapping with one of the query kinds."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    task: Name | None = None
    symbol: Name | None = None
    requires: Requirements | None = None
    _bare: bool = PrivateAttr(default=False)  # written as a bare task id

    @model_validator(mode="wrap")
    @classmethod
    def _item(cls, value: Any, handler):
        if isinstance(value, str):
            if not value.strip():
                raise ValueError(f"an empty task id; an item is {_ITEM_FORMS}")
            query = handler({"task": value})
            query._bare = True
            return query
        if not isinstance(value, dict | _Query):
            raise ValueError(f"must be {_ITEM_FORMS} (got {describe_value(value)})")
        return handler(value)

    @field_validator("task", "symbol", "requires", mode="before")
    @classmethod
    def _not_null(cls, value, info: ValidationInfo):
        if value is None:
            raise ValueError("must be a list of feature names or a mapping feature -> weight"
                             if info.field_name == "requires" else "must be a task id")
        return value

    @model_validator(mode="after")
    def _one_kind(self) -> _Query:
        given = [k for k in ITEM_KINDS if getattr(self, k) is not None]
        if len(given) > 1:
            raise ValueError(f"has both {' and '.join(given)}: give only one")
        if not given:
            raise ValueError(f"an empty mapping; an item is {_ITEM_FORMS}")
        return self

    @property
    def kind(self) -> str:
        return next(k for k in ITEM_KINDS if getattr(self, k) is not None)

    def as_query(self) -> dict:
        kind = self.kind
        value = getattr(self, kind)
        return {kind: dict(value) if kind == "requires" else value}


class _TasksFile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    tasks: list[_Query] = Field(min_length=1)

    @model_validator(mode="after")
    def _cross_check(self, info: ValidationInfo) -> _TasksFile:
        scenario = (info.context or {}).get("scenario")
        if scenario is None:
            return self
        ids, names = scenario.task_ids, scenario.feature_names
        known_ids, known_names = set(ids), set(names)
        for i, q in enumerate(self.tasks):
            if q.kind == "requires":
                for j, feature in enumerate(q.requires):
                    if feature not in known_names:
                        raise ScenarioError(f"unknown feature '{feature}'"
                                            f"{suggest(feature, names)}",
                                            ("tasks", i, "requires", j))
                continue
            task = getattr(q, q.kind)
            if task not in known_ids:
                loc = ("tasks", i) if q._bare else ("tasks", i, q.kind)
                raise ScenarioError(f"unknown task '{task}'{suggest(task, ids)}", loc)
        return self


_FIELDS = {1: ("tasks",), 3: ITEM_KINDS}  # the fields allowed at the top level, and in an item


def _problem(exc: ValidationError) -> ScenarioError:
    """The first problem, as for scenarios, with a suggestion for an unknown field."""
    errors = exc.errors(include_url=False)
    first = errors[0]
    if first["type"] == "missing":
        # A misspelled field is both missing and unknown: name the misspelling.
        parent = first["loc"][:-1]
        first = next((e for e in errors if e["type"] == "extra_forbidden"
                      and e["loc"][:-1] == parent), first)
    if first["type"] != "extra_forbidden":
        return first_problem(exc)
    loc = tuple(first["loc"])
    allowed = _FIELDS.get(len(loc), ())
    hint = suggest(str(loc[-1]), allowed) or f" (expected {' or '.join(allowed)})"
    return ScenarioError(f"unknown field{hint}", loc)


def validate_tasks(data: Any, scenario: Scenario | str | Path,
                   source: str = "<data>") -> list[dict]:
    """Validate plain data (as read from a tasks file) against ``scenario``.

    Returns one query dict per item, in order: ``{"task": id}``,
    ``{"symbol": id}`` or ``{"requires": {feature: weight}}``.

    Raises
    ------
    ScenarioError
        One message naming ``source``, the place (``tasks[2].requires[1]``) and
        the problem, with a suggestion for a misspelled task id, feature or field.
    """
    scenario = load_scenario(scenario)
    if not isinstance(data, dict):
        kinds = {list: "a list (put it under 'tasks:')", str: "a string", int: "a number",
                 float: "a number", bool: "a boolean"}
        got = "an empty file" if data is None else kinds.get(type(data),
                                                             f"a {type(data).__name__}")
        raise ScenarioError(f"the top level must be a mapping with a list under 'tasks'; "
                            f"got {got}", source=source)
    try:
        parsed = _TasksFile.model_validate(data, context={"scenario": scenario})
    except ValidationError as exc:
        raise _problem(exc).located(source) from None
    except ScenarioError as exc:
        raise exc.located(source) from None
    return [q.as_query() for q in parsed.tasks]


def load_tasks(path: str | Path, scenario: Scenario | str | Path) -> list[dict]:
    """Read and validate a tasks file (YAML or JSON) against ``scenario``.

    Returns the query dicts of :func:`validate_tasks`, ready for :func:`dispatch`.
    """
    path = Path(path)
    try:
        data = read_data(path, builtins=False)
    except ScenarioError as exc:
        raise exc.located(str(path)) from None
    return validate_tasks(data, scenario, str(path))


# -- dispatching ----------------------------------------------------------------------
@dataclass(frozen=True)
class Dispatch:
    """Tasks dispatched to robots, one task per robot.

    Attributes
    ----------
    assignments : list of dict
        ``{"task", "robot", "coverage"}`` for every task that got a robot, in
        the order of the tasks: its label (the task id, ``symbol:ID`` or the
        required features joined with ``+``; ``#2``, ``#3``... on a label's
        repeats), the robot's name and its weighted
        coverage of the task's requirements.
    waiting : list of dict
        ``{"task", "robot", "reason"}`` for every task left without a robot,
        in order: the robot it waits for (its best-ranked suitable robot, busy
        with another task), or ``None`` when no robot has any of its
        requirements.
    total_coverage : float
        The sum of the assignments' coverages.
    """

    assignments: list[dict]
    waiting: list[dict]
    total_coverage: float

    def to_dict(self) -> dict:
        """The JSON form printed by ``socm dispatch --json``."""
        return {"assignments": [dict(a) for a in self.assignments],
                "waiting": [dict(w) for w in self.waiting],
                "total_coverage": self.total_coverage}


def _normalize(query: Any, i: int) -> dict:
    if isinstance(query, str):
        return {"task": query}
    if not isinstance(query, Mapping):
        raise InputError(f"query {i}: must be a task id or a mapping with one of task, symbol "
                         f"or requires, got {describe_value(query)}")
    given = [k for k in query if query[k] is not None]
    if len(given) != 1 or given[0] not in ITEM_KINDS:
        raise InputError(f"query {i}: give exactly one of task, symbol or requires, got "
                         f"{describe_value(dict(query))}")
    return {given[0]: query[given[0]]}


def _label(query: dict) -> str:
    kind, value = next(iter(query.items()))
    if kind == "task":
        return value
    if kind == "symbol":
        return f"symbol:{value}"
    return "+".join(value)


def _unique(labels: list[str]) -> list[str]:
    """Labels told apart: a label's second and later occurrences get ``#2``, ``#3``..."""
    seen: dict[str, int] = {}
    out = []
    for label in labels:
        seen[label] = seen.get(label, 0) + 1
        out.append(label if seen[label] == 1 else f"{label}#{seen[label]}")
    return out


def dispatch(model: SOCM | Ensemble, queries: Sequence[dict | str], optimal: bool = False,
             method: str = "associative") -> Dispatch:
    """Dispatch ``queries`` to the robots of a fitted ``model``, one task per robot.

    Parameters
    ----------
    model : SOCM or Ensemble
        A fitted model; an ensemble ranks by consensus (see
        :meth:`Ensemble.rank_many`).
    queries : list of dict (or str)
        ``{"task": id}``, ``{"symbol": id}`` or ``{"requires": features}``
        (a list of names or a mapping name -> weight), as :func:`load_tasks`
        returns; a bare string is a task id.
    optimal : bool
        ``False`` (default): the tasks in order, each to its best free
        suitable robot in the model's ranking. ``True``: the assignment that
        maximises the total coverage (Hungarian method; zero-coverage pairs
        are never assigned).
    method : {"associative", "domain"}
        The model's ranking (see :meth:`SOCM.rank_many`).

    Returns
    -------
    Dispatch
        A robot's coverage of a task is its weighted coverage of the task's
        requirements: those given, or for a task id or a symbol the learned
        task's. Suitable robots are those with coverage > 0.
    """
    check_choice("method", method, METHODS)
    model._check_fitted()
    scn = model.scenario_
    normalized = []
    requirements = []
    for i, query in enumerate(queries):
        q = _normalize(query, i)
        try:
            validated, _, stated = model.query_vector(**q)
        except InputError as exc:
            raise InputError(f"query {i}: {exc}") from None
        if "symbol" in q:
            stated = dict(scn.tasks[task_index(scn, q["symbol"])].requires)
        normalized.append(validated)
        requirements.append(stated)
    n, m = len(normalized), len(scn.robots)
    if n == 0:
        return Dispatch([], [], 0.0)
    rank = np.empty((n, m), dtype=np.int64)
    for kind in ITEM_KINDS:
        rows = [i for i, q in enumerate(normalized) if kind in q]
        if rows:
            rank[rows] = model.rank_many(**{kind: [normalized[i][kind] for i in rows]},
                                         method=method)
    R = np.array([attribute_code(scn, r) for r in requirements])
    cov = coverage(R, capability_matrix(scn))
    robot = hungarian(cov) if optimal else sequential(rank, cov > 0)
    labels = _unique([_label(q) for q in normalized])
    names = scn.robot_names
    holder = {int(j): labels[i] for i, j in enumerate(robot) if j >= 0}
    assignments, waiting = [], []
    for i, j in enumerate(robot):
        if j >= 0:
            assignments.append({"task": labels[i], "robot": names[j],
                                "coverage": float(cov[i, j])})
            continue
        suitable = [int(r) for r in rank[i] if cov[i, r] > 0]
        if not suitable:
            waiting.append({"task": labels[i], "robot": None, "reason": _NOBODY})
            continue
        best = suitable[0]
        # Every suitable robot is busy: greedy takes a free one when there is, and the
        # optimal assignment would gain by adding any free suitable pair.
        reason = (f"every suitable robot is busy ({names[best]} with {holder[best]})"
                  if best in holder else "every suitable robot is busy")
        waiting.append({"task": labels[i], "robot": names[best], "reason": reason})
    total = math.fsum(a["coverage"] for a in assignments)
    return Dispatch(assignments, waiting, total)
