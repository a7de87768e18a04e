"""Tasks files: a list of queries to dispatch, as YAML (``.yaml``/``.yml``) or JSON::

    tasks:
      - Door                                # a learned task id
      - {symbol: Stairs}                    # a task id, symbol code only
      - {requires: [Fast, Aquatic]}         # requirements: a list of features,
      - {requires: {Fast: 0.5, Arm: 1.0}}   # or a mapping feature -> weight in (0, 1]

``{task: ID}`` is the long form of a bare task id. Every item is read by
:meth:`socm.Query.parse`, so it fails as the same query would anywhere else.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..core.errors import InputError, ScenarioError, suggest
from ..core.names import unknown
from ..core.query import ANSWERED_KINDS, Query
from ..core.scenario import Scenario, as_scenario, top_level_error
from .data import read_data

__all__ = ["load_tasks", "validate_tasks"]


def validate_tasks(data: Any, scenario: Scenario | str | Path,
                   source: str = "<data>") -> list[Query]:
    """Validate plain data (as read from a tasks file) against ``scenario``.

    Returns one :class:`~socm.Query` per item, in order.

    Raises
    ------
    InputError
        One message naming ``source``, the place (``tasks[2].requires[1]``) and
        the problem, with a suggestion for a misspelled task id, feature or field.
    """
    scenario = as_scenario(scenario)
    if not isinstance(data, dict):
        raise top_level_error(data, "a list under 'tasks'", source, " (put it under 'tasks:')")
    extra = [k for k in data if k != "tasks"]
    if extra:
        key = str(extra[0])
        hint = suggest(key, ("tasks",)) or " (expected tasks)"
        raise ScenarioError(f"unknown field{hint}", (extra[0],), source, code="unknown_field")
    items = data.get("tasks")
    if items is None:
        raise ScenarioError("missing required field", ("tasks",), source, code="missing_field")
    if not isinstance(items, list):
        raise ScenarioError("must be a list of tasks", ("tasks",), source, code="wrong_type")
    if not items:
        raise ScenarioError("must list at least one task", ("tasks",), source, code="empty")
    ids, names = scenario.task_ids, scenario.feature_names
    out = []
    for i, item in enumerate(items):
        loc = ("tasks", i)
        try:
            q = Query.parse(item, loc)
            if q.kind not in ANSWERED_KINDS:
                raise ScenarioError(f"{q.kind} items are not dispatched by this release",
                                    loc + (q.kind,), code="invalid_query")
            if isinstance(item, str) and q.task_id is not None and q.task_id not in ids:
                # (the item is the task id)
                raise unknown("task", q.task_id, ids, loc)
            q.check(ids, names, loc)
        except InputError as exc:
            raise ScenarioError(exc.message, exc.loc, source, code=exc.code) from None
        out.append(q)
    return out


def load_tasks(path: str | Path, scenario: Scenario | str | Path) -> list[Query]:
    """Read and validate a tasks file (YAML or JSON) against ``scenario``: the queries
    of :func:`validate_tasks`, ready for :func:`socm.core.dispatch.dispatch`."""
    path = Path(path)
    try:
        data = read_data(path, builtins=False)
    except InputError as exc:
        raise exc.located(str(path)) from None
    return validate_tasks(data, scenario, str(path))
