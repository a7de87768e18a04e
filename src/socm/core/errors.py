"""The error contract: every problem a user can cause is an :class:`InputError`.

An error is data, as pydantic's are: a stable ``code`` (one of :data:`CODES`),
a ``loc`` (where, as a path such as ``("tasks", 3, "requires", 1)``), an
optional ``source`` (the file or option it came from) and a ``message``. The
command line prints ``str(error)`` (``source: loc: message``) on one line
and exits with code 2; the service answers ``to_dict()`` as JSON with a 4xx
status. Anything else that escapes is a bug.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Any

__all__ = ["CODES", "InputError", "Loc", "ModelFileError", "OutputError", "ParameterError",
           "QueryError", "ScenarioError", "describe_value", "format_loc", "some", "suggest"]

#: Where in an input a problem is: keys and indices, outermost first.
Loc = tuple[str | int, ...]

#: Every error code, with what it means (docs/errors.md lists the same table).
CODES: dict[str, str] = {
    "invalid_input": "input that is wrong in a way no other code names",
    # files
    "file_not_found": "no file at the path given",
    "not_a_file": "the path is a directory, a device or another non-file",
    "unsupported_file_type": "the file name's extension is not one socm reads",
    "unreadable_file": "the file exists but cannot be read or decoded as UTF-8",
    "malformed_file": "the file is not valid YAML or JSON",
    "too_large": "a file, a document or a request past a documented size bound",
    "too_deep": "data nested deeper than the documented bound",
    # structure and values
    "wrong_type": "a value of the wrong kind (a string for a list, a boolean for a number)",
    "missing_field": "a required field is absent",
    "unknown_field": "a field socm does not know",
    "duplicate_key": "a key given twice in one YAML or JSON mapping",
    "empty": "a list or a set that must hold at least one item holds none",
    "out_of_range": "a number outside its allowed interval, or not finite",
    "invalid_choice": "a value that is not one of a fixed set of choices",
    # names
    "invalid_name": "a name that is empty, too long, or holds a forbidden character",
    "duplicate_name": "two features, tasks or robots with the same name",
    "duplicate_feature": "a feature given twice in one requirement or capability set",
    "unknown_feature": "a feature the scenario does not define",
    "unknown_task": "a task id the scenario does not define",
    "unknown_robot": "a robot name the fleet does not hold",
    # the fleet service
    "not_found": "a task or robot that does not exist (HTTP 404)",
    "conflict": "a name taken, or a task whose status does not allow the change (HTTP 409)",
    "unauthorized": "no token, or a token the service does not know (HTTP 401)",
    "forbidden": "a token whose role may not do this (HTTP 403)",
    "malformed_request": "a request body that is not JSON, or a parameter of the wrong form",
    "method_not_allowed": "an HTTP method the path does not take (HTTP 405)",
    "unavailable": "the service's database does not answer (HTTP 503)",
    "too_many_requests": "past a documented bound on open event streams or WebSockets "
                         "waiting for a token (HTTP 429)",
    "too_slow": "an event stream whose client fell too far behind: it reconnects with "
                "the after= the error names (WebSocket close 4410)",
    # queries and parameters
    "invalid_query": "not exactly one of task, symbol, requires or cue",
    "invalid_parameter": "a parameter name the estimator does not take",
    # model files and outputs
    "invalid_model_file": "a file that is not a readable socm model",
    "unsupported_version": "a model file written by a socm that this one cannot read",
    "wrong_model_kind": "a single-map file read as an ensemble, or the reverse",
    "cannot_write": "an output path that cannot be written",
    # resources
    "out_of_memory": "a run too large for this machine's memory",
    "unreachable": "a server (a Dask scheduler, the fleet service) that does not answer",
    "not_a_service": "a URL that answers, but not as a socm service (an HTML page, a "
                     "redirect, JSON of another shape)",
}


def format_loc(loc: Loc) -> str:
    """Render a location as ``tasks[3].requires[1]``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


class InputError(ValueError):
    """A problem with user input: ``code``, ``loc``, ``source`` and ``message``.

    A :class:`ValueError`, so code written against earlier releases that
    caught ValueError still catches it.
    """

    #: The code a subclass raises when none is given.
    default_code = "invalid_input"

    def __init__(self, message: str, loc: Loc = (), source: str | None = None, *,
                 code: str | None = None) -> None:
        self.message = message
        self.loc: Loc = tuple(loc)
        self.source = source
        self.code = code or self.default_code
        if self.code not in CODES:  # a typo here would break the documented contract
            raise AssertionError(f"undocumented error code {self.code!r}")
        super().__init__(str(self))

    def __str__(self) -> str:
        parts = [p for p in (self.source, format_loc(self.loc)) if p]
        return ": ".join([*parts, self.message])

    def _copy(self, loc: Loc, source: str | None) -> InputError:
        return type(self)(self.message, loc, source, code=self.code)

    def located(self, source: str) -> InputError:
        """The same error, attributed to ``source`` (a file, an option)."""
        return self._copy(self.loc, source)

    def within(self, *prefix: str | int) -> InputError:
        """The same error, its location under ``prefix`` (``within("tasks", 2)``)."""
        return self._copy(tuple(prefix) + self.loc, self.source)

    def to_dict(self) -> dict[str, Any]:
        """``{"code", "loc", "message"}``: what the service answers."""
        return {"code": self.code, "loc": list(self.loc), "message": self.message}


class ScenarioError(InputError):
    """A problem in a scenario, fleet or tasks file (or the same data from Python)."""


class QueryError(InputError):
    """A query that cannot be asked of a model."""


class ParameterError(InputError):
    """An estimator parameter that breaks its declared constraint."""

    default_code = "out_of_range"


class ModelFileError(InputError):
    """A file that is not a readable socm model."""

    default_code = "invalid_model_file"


class OutputError(InputError):
    """An output path that cannot be written."""

    default_code = "cannot_write"


def suggest(name: str, choices: Iterable[str]) -> str:
    """A ``" (did you mean 'X'?)"`` suffix when ``name`` is close to a choice."""
    choices = list(choices)
    close = difflib.get_close_matches(name, choices, n=1, cutoff=0.6)
    if not close:
        lowered = {c.lower(): c for c in choices}
        if name.lower() in lowered:
            close = [lowered[name.lower()]]
    return f" (did you mean '{close[0]}'?)" if close else ""


def some(names: list[str], shown: int = 20) -> str:
    """Names for a message: all of a short list, the first ``shown`` of a long one."""
    more = len(names) - shown
    return ", ".join(names[:shown]) + (f" ... ({more} more)" if more > 0 else "")


def describe_value(value: object, limit: int = 40) -> str:
    """A value as a message quotes it: its repr, cut to ``limit`` characters.

    Containers are rendered only as far as the limit needs, never whole: a
    hostile value (a YAML alias bomb, deep nesting) costs no more to describe
    than a short one.
    """
    text = _short_repr(value, limit + 1, 0)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _short_repr(value: object, budget: int, depth: int) -> str:
    if depth > 3:
        return "..."
    if isinstance(value, dict):
        parts: list[str] = []
        used = 0
        for k, v in value.items():
            part = f"{_short_repr(k, budget, depth + 1)}: {_short_repr(v, budget, depth + 1)}"
            parts.append(part)
            used += len(part) + 2
            if used > budget:
                break
        return "{" + ", ".join(parts) + "}"
    if isinstance(value, list | tuple):
        parts = []
        used = 0
        for v in value:
            parts.append(_short_repr(v, budget, depth + 1))
            used += len(parts[-1]) + 2
            if used > budget:
                break
        open_, close = ("[", "]") if isinstance(value, list) else ("(", ")")
        return open_ + ", ".join(parts) + close
    if isinstance(value, str) and len(value) > budget:
        return repr(value[:budget])
    return repr(value)
