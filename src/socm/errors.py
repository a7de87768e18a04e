"""Errors raised for bad user input.

Every problem a user can cause (a wrong file, option or query) raises
:class:`InputError`; the command line turns it into one line on stderr and
exit code 2. Anything else is a bug.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class InputError(ValueError):
    """A problem with user input, with a message that says what and where."""


class ScenarioError(InputError):
    """An invalid scenario, located by ``source`` (file) and ``loc`` (field path)."""

    def __init__(self, message: str, loc: tuple = (), source: str | None = None):
        self.message = message
        self.loc = tuple(loc)
        self.source = source
        super().__init__(self._render())

    def _render(self) -> str:
        where = format_loc(self.loc)
        parts = [p for p in (self.source, where) if p]
        return ": ".join([*parts, self.message])

    def located(self, source: str) -> ScenarioError:
        """The same error, attributed to ``source``."""
        return ScenarioError(self.message, self.loc, source)


class ModelFileError(InputError):
    """A file that is not a readable socm model."""


def format_loc(loc: Iterable) -> str:
    """Render a pydantic-style location as ``tasks[3].requires[1]``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else str(part)
    return out


def suggest(name: str, choices: Iterable[str]) -> str:
    """A ``" (did you mean 'X'?)"`` suffix when ``name`` is close to a choice."""
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    if not close:
        lowered = {c.lower(): c for c in choices}
        if name.lower() in lowered:
            close = [lowered[name.lower()]]
    return f" (did you mean '{close[0]}'?)" if close else ""


def describe_value(value) -> str:
    """A value as an error message quotes it: its repr, cut to 40 characters."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def check_choice(name: str, value, choices: tuple[str, ...]) -> None:
    """Raise :class:`InputError` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise InputError(f"{name} must be one of {', '.join(choices)}, got {value!r}")
