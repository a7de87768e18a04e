"""Dispatch: a list of tasks to the robots of a fitted model, one task per robot.

The paper's setting is ND-SR-ST-IA (non-dependent tasks, single-robot tasks,
single-task robots, instantaneous allocation): a robot does one task at a
time. :func:`dispatch` takes the tasks in the order given and gives each the
best *free* robot in the model's ranking for it (``rank_many``) among its
*suitable* robots, those with a weighted coverage > 0 of the task's
requirements. With ``optimal=True`` the robots are instead assigned by the
Hungarian method over the same coverages, maximising the total
(:func:`socm.core.assignment.hungarian`).

A task that gets no robot waits: for its best-ranked suitable robot when it
has one (all of them are busy), or with robot ``None`` when no robot has any
of its requirements.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .allocation import METHODS, Allocator, coverage
from .assignment import hungarian, sequential
from .encoding import attribute_code, capability_matrix, task_index
from .errors import InputError
from .params import check_choice
from .query import ANSWERED_KINDS, Query, QueryLike

__all__ = ["Dispatch", "dispatch", "labels_of"]

_NOBODY = "no robot has any of its requirements"


@dataclass(frozen=True)
class Dispatch:
    """Tasks dispatched to robots, one task per robot.

    Attributes
    ----------
    assignments : list of dict
        ``{"task", "robot", "coverage"}`` for every task that got a robot, in
        the order of the tasks: its label (see :func:`labels_of`), the robot's
        name and its weighted
        coverage of the task's requirements.
    waiting : list of dict
        ``{"task", "robot", "reason"}`` for every task left without a robot,
        in order: the robot it waits for (its best-ranked suitable robot, busy
        with another task), or ``None`` when no robot has any of its
        requirements.
    total_coverage : float
        The sum of the assignments' coverages.
    """

    assignments: list[dict[str, Any]]
    waiting: list[dict[str, Any]]
    total_coverage: float

    def to_dict(self) -> dict[str, Any]:
        """The JSON form printed by ``socm dispatch --json``."""
        return {"assignments": [dict(a) for a in self.assignments],
                "waiting": [dict(w) for w in self.waiting],
                "total_coverage": self.total_coverage}


def labels_of(queries: Sequence[Query], task_ids: Collection[str]) -> list[str]:
    """One label per query, all different, none passing one item off as another.

    A task is its id, a symbol ``symbol:ID``, a requirement list its features
    joined by ``+`` (``requires:...`` when that spells a task id). A label's
    later occurrences get the first free ``#2``, ``#3``..., never a label
    already used or the id of another task (a task may be called ``Look#2``).
    """
    ids = set(task_ids)
    taken: set[str] = set()
    out = []
    for q in queries:
        base = q.label()
        if q.kind != "task" and base in ids:
            base = f"{q.kind}:{base}"
        label, k = base, 1
        while label in taken or (label in ids and label != q.task_id):
            k += 1
            label = f"{base}#{k}"
        taken.add(label)
        out.append(label)
    return out


def dispatch(model: Allocator, queries: Sequence[QueryLike], optimal: bool = False,
             method: str = "associative") -> Dispatch:
    """Dispatch ``queries`` to the robots of a fitted ``model``, one task per robot.

    Parameters
    ----------
    model : SOCM or Ensemble
        A fitted model; an ensemble ranks by consensus (see
        :meth:`Ensemble.rank_many`).
    queries : list of Query (or what :meth:`Query.parse` reads)
        A bare string is a task id; ``{"symbol": id}``, ``{"requires": ...}``.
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
    first = model.members[0]  # (NotFittedError here on a model not fitted yet)
    scn = model.scenario_
    parsed: list[Query] = []
    requirements = []
    for i, query in enumerate(queries):
        try:
            q, _, stated = model.query_vector(Query.parse(query))
        except InputError as exc:
            raise exc.within("queries", i) from None
        if q.kind == "symbol" and q.task_id is not None:
            stated = dict(scn.tasks[task_index(scn, q.task_id)].requires)
        elif q.kind == "cue":  # judged on what the cue is completed into
            completed = first.complete_many([stated])[0][0]
            stated = {f: float(w) for f, w in zip(scn.feature_names, completed, strict=True)
                      if w > 0}
        parsed.append(q)
        requirements.append(stated)
    n, m = len(parsed), len(scn.robots)
    if n == 0:
        return Dispatch([], [], 0.0)
    rank = np.empty((n, m), dtype=np.int64)
    for kind in ANSWERED_KINDS:
        rows = [i for i, q in enumerate(parsed) if q.kind == kind]
        if rows:
            # feature sets or task ids, as the kind (the keyword they go to) says
            values: list[Any] = [parsed[i].weights if kind in ("requires", "cue")
                                 else parsed[i].task_id for i in rows]
            rank[rows] = model.rank_many(**{kind: values}, method=method)
    R = np.array([attribute_code(scn, r) for r in requirements])
    cov = coverage(R, capability_matrix(scn))
    robot = hungarian(cov) if optimal else sequential(rank, cov > 0)
    labels = labels_of(parsed, scn.task_ids)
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
