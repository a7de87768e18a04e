"""Scenario and fleet files."""

from __future__ import annotations

from pathlib import Path

from ..core import scenario as core_scenario
from ..core.errors import InputError, ScenarioError
from ..core.scenario import (
    Robot,
    Scenario,
    as_scenario,
    top_level_error,
    validate_robots,
    validate_scenario,
)
from .data import read_data

__all__ = ["load_fleet", "load_scenario"]


def _read_scenario(path: Path) -> Scenario:
    try:
        data = read_data(path)
    except InputError as exc:
        raise exc.located(str(path)) from None
    return validate_scenario(data, str(path))


def load_scenario(source: str | Path | Scenario) -> Scenario:
    """Load and validate a scenario.

    Parameters
    ----------
    source : str, Path or Scenario
        A path to a ``.yaml``, ``.yml`` or ``.json`` file, or the name of a
        built-in scenario (``"paper"``: Tables I and II of the paper).

    Raises
    ------
    InputError
        One message naming the file, the field (``tasks[3].requires[1]``) and
        the problem, with a suggestion for a misspelled feature.
    """
    return as_scenario(source)


def load_fleet(path: str | Path, feature_names: list[str]) -> list[Robot]:
    """Read a fleet file: a mapping with a list under ``robots:`` (the robots of a
    scenario file, in the same form), checked against ``feature_names``."""
    path = Path(path)
    try:
        data = read_data(path, builtins=False)
    except InputError as exc:
        raise exc.located(str(path)) from None
    if not isinstance(data, dict):
        raise top_level_error(data, "a list under 'robots'", str(path),
                              " (put it under 'robots:')")
    extra = [k for k in data if k != "robots"]
    if extra:
        raise ScenarioError("unknown field (a fleet file holds only 'robots')", (extra[0],),
                            str(path), code="unknown_field")
    if "robots" not in data:
        raise ScenarioError("missing required field", ("robots",), str(path),
                            code="missing_field")
    try:
        return validate_robots(data["robots"], feature_names)
    except InputError as exc:
        raise exc.located(str(path)) from None


core_scenario.read_file = _read_scenario
