"""The one query type: what is asked of a model, however it arrives.

A :class:`Query` is one of

- ``task``: a learned task by id (its symbol and its requirements);
- ``symbol``: a task id as a bare symbol code (section III, Fig. 7);
- ``requires``: the complete requirement list of a (possibly novel) task;
- ``cue``: some of a task's requirements, for the model to complete
  (:mod:`socm.core.cue`).

Python keywords (``allocate(requires=[...])``), items of a tasks file
(``Door``, ``{requires: [A, B]}``), the command line (``--requires "A,B=0.5"``)
and, later, the HTTP API all go through this module's parser, so the same
mistake gives the same error everywhere.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass
from typing import Any

from .errors import InputError, Loc, QueryError, describe_value, suggest
from .names import FeatureSetLike, clean_name, feature_weights, unknown

__all__ = ["ANSWERED_KINDS", "QUERY_KINDS", "Query", "QueryLike"]

#: Every kind a query may have, in the order errors list them.
QUERY_KINDS = ("task", "symbol", "requires", "cue")
#: The kinds a model answers in this release.
ANSWERED_KINDS = QUERY_KINDS
_BY_ID = ("task", "symbol")
_FORMS = "a task id, {symbol: ID}, {requires: [features]} or {cue: [features]}"


@dataclass(frozen=True, slots=True)
class Query:
    """One query: its ``kind`` and its ``value``.

    ``value`` is a task id (``task``, ``symbol``) or a tuple of ``(feature,
    weight)`` pairs in the order given (``requires``, ``cue``). Build one
    with :meth:`of`, :meth:`parse` or :meth:`from_text`; they validate.
    """

    kind: str
    value: str | tuple[tuple[str, float], ...]

    # -- building ----------------------------------------------------------------------
    @classmethod
    def of(cls, *, task: str | None = None, symbol: str | None = None,
           requires: FeatureSetLike | None = None, cue: FeatureSetLike | None = None,
           loc: Loc = ()) -> Query:
        """From keywords: exactly one of ``task``, ``symbol``, ``requires``, ``cue``."""
        given = {k: v for k, v in (("task", task), ("symbol", symbol), ("requires", requires),
                                   ("cue", cue)) if v is not None}
        if len(given) != 1:
            got = f" (got {', '.join(given)})" if given else ""
            raise QueryError(f"give exactly one of {', '.join(QUERY_KINDS[:-1])} or "
                             f"{QUERY_KINDS[-1]}{got}", loc, code="invalid_query")
        ((kind, value),) = given.items()
        return cls._make(kind, value, loc + (kind,))

    @classmethod
    def parse(cls, data: Any, loc: Loc = ()) -> Query:
        """From plain data, as a tasks file or a request body holds it: a task id, or a
        mapping with one key (``{symbol: ID}``, ``{requires: [...]}``, ...)."""
        if isinstance(data, Query):
            return data
        if isinstance(data, str):
            return cls._make("task", data, loc)
        if not isinstance(data, Mapping):
            raise QueryError(f"must be {_FORMS} (got {describe_value(data)})", loc,
                             code="wrong_type")
        if not data:
            raise QueryError(f"an empty mapping; a query is {_FORMS}", loc, code="invalid_query")
        unknown_keys = [k for k in data if k not in QUERY_KINDS]
        if unknown_keys:
            key = unknown_keys[0]
            hint = suggest(str(key), QUERY_KINDS) or f" (expected {' or '.join(QUERY_KINDS)})"
            raise QueryError(f"unknown field{hint}", loc + (key,), code="unknown_field")
        if len(data) > 1:
            raise QueryError(f"has both {' and '.join(data)}: give only one", loc,
                             code="invalid_query")
        ((kind, value),) = data.items()
        if value is None:
            what = "a task id" if kind in _BY_ID else "a list of feature names or a mapping " \
                                                      "feature -> weight"
            raise QueryError(f"must be {what}", loc + (kind,), code="wrong_type")
        return cls._make(kind, value, loc + (kind,))

    @classmethod
    def from_text(cls, kind: str, text: str) -> Query:
        """From command-line text: a task id, or ``"Fast, Aquatic=0.5"`` for features.
        Errors are located at the option, ``--requires``."""
        loc = (f"--{kind}",)
        items: dict[str, float] = {}
        if kind not in _BY_ID:
            for item in text.split(","):
                name, sep, weight = item.partition("=")
                name = name.strip()
                if not name:
                    raise QueryError(f"{text!r} has an empty feature name (separate features "
                                     "with commas)", loc, code="invalid_name")
                if name in items:
                    raise QueryError(f"'{name}' is given twice", loc, code="duplicate_feature")
                try:
                    items[name] = float(weight) if sep else 1.0
                except ValueError:
                    raise QueryError(f"weight of '{name}' must be a number in (0, 1], got "
                                     f"{weight.strip()!r}", loc, code="wrong_type") from None
        try:
            return cls._make(kind, text if kind in _BY_ID else items, ())
        except InputError as exc:
            raise QueryError(exc.message, loc, code=exc.code) from None

    @classmethod
    def _make(cls, kind: str, value: object, loc: Loc) -> Query:
        if kind in _BY_ID:
            return cls(kind, clean_name(value, "a task id", loc))
        return cls(kind, tuple(feature_weights(value, loc=loc).items()))

    # -- reading -----------------------------------------------------------------------
    # (The value's type says which kind of query it is: a task id for ``task`` and
    # ``symbol``, feature pairs for ``requires`` and ``cue``; :meth:`_make` makes sure.)
    @property
    def task_id(self) -> str | None:
        """The task id of a ``task`` or ``symbol`` query, else ``None``."""
        return self.value if isinstance(self.value, str) and self.kind in _BY_ID else None

    @property
    def weights(self) -> dict[str, float]:
        """The stated features of a ``requires`` or ``cue`` query (``{}`` for the others)."""
        return {} if isinstance(self.value, str) or self.kind in _BY_ID else dict(self.value)

    def to_dict(self) -> dict[str, str | dict[str, float]]:
        """``{"task": id}``, ``{"symbol": id}``, ``{"requires": {...}}`` or ``{"cue": {...}}``."""
        return {self.kind: self.value if isinstance(self.value, str) else dict(self.value)}

    def label(self) -> str:
        """A short label: the task id, ``symbol:ID``, ``A+B`` or ``cue:A+B``."""
        if isinstance(self.value, str):
            return self.value if self.kind == "task" else f"symbol:{self.value}"
        joined = "+".join(name for name, _ in self.value)
        return joined if self.kind == "requires" else f"cue:{joined}"

    def check(self, task_ids: Collection[str], feature_names: Collection[str], loc: Loc = ()
              ) -> Query:
        """This query, if every name in it is one of the scenario's; else ``unknown_task``
        or ``unknown_feature``, located at ``loc + (kind, ...)``."""
        if isinstance(self.value, str):
            if self.value not in task_ids:
                raise unknown("task", self.value, list(task_ids), loc + (self.kind,))
            return self
        for j, (name, _) in enumerate(self.value):
            if name not in feature_names:
                raise unknown("feature", name, list(feature_names), loc + (self.kind, j))
        return self


#: A query as a caller gives one: a :class:`Query`, or what :meth:`Query.parse` reads (a
#: task id, or a mapping with one key: ``{"symbol": ID}``, ``{"requires": [...]}``, ...).
QueryLike = Query | str | Mapping[str, Any]
