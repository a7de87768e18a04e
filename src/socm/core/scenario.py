"""The scenario model: features, tasks and robots (the paper's Tables I and II).

A scenario, as plain data (what a YAML or JSON file holds)::

    name: my-fleet
    features:
      - {name: Camera, group: sensor}
    tasks:
      - {id: Look, name: Look around, requires: [Camera]}
    robots:
      - {name: Rover, capabilities: {Camera: 0.5}}

``requires`` and ``capabilities`` are feature sets (:mod:`socm.core.names`).
After validation both are always mappings, in the order given. A task may say
what a robot does there, in VDA 5050's shape (``action: {actionType, blockingType,
actionParameters}``), and a robot which vehicle it is on a VDA 5050 network
(``vda: {manufacturer, serialNumber}``). Reading files is :mod:`socm.io`'s part;
this module validates data.
"""

from __future__ import annotations

import functools
import json
import warnings
from collections.abc import Callable, Iterable, Sequence
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, model_validator

from . import _io_hooks
from .errors import InputError, Loc, ScenarioError, describe_value, format_loc
from .names import clean_feature_name, clean_name, feature_weights, unknown

__all__ = ["BUILTIN", "Action", "ActionParameter", "Feature", "Robot", "Scenario",
           "ScenarioWarning", "Task", "VdaBinding", "as_scenario", "first_problem",
           "validate_robots", "validate_scenario"]

BUILTIN = {"paper": "paper.yaml", "field": "field.yaml"}
# libyaml's dumper where PyYAML was built with it: same output, faster.
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)

Name = Annotated[str, BeforeValidator(clean_name)]
FeatureName = Annotated[str, BeforeValidator(clean_feature_name)]
#: A feature set, possibly empty (a robot may have nothing).
FeatureSet = Annotated[dict[str, float],
                       BeforeValidator(lambda v: feature_weights(v, allow_empty=True))]
#: What a task requires: a non-empty feature set.
Requirements = Annotated[dict[str, float], BeforeValidator(feature_weights)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Feature(_Model):
    """A hardware feature: a sensor, an actuator or a descriptor."""

    name: FeatureName
    group: Literal["sensor", "actuator", "descriptor"]


#: A VDA 5050 manufacturer or serial number: a level of an MQTT topic, so the
#: standard's characters only (section 6.3).
VdaName = Annotated[str, Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_.:-]+$")]
#: An action parameter's value (VDA 5050: array, boolean, number or string).
ParameterValue = str | bool | int | float | list[str | bool | int | float]


class ActionParameter(_Model):
    key: Annotated[str, Field(min_length=1, max_length=200)]
    value: ParameterValue


class Action(_Model):
    """What a robot does at a task, in VDA 5050's shape (section 6.8): its type, whether
    it blocks driving (``HARD``: the robot stands still, the default), and parameters."""

    actionType: Annotated[str, Field(min_length=1, max_length=200)]  # noqa: N815 (VDA 5050)
    blockingType: Literal["NONE", "SOFT", "HARD"] = "HARD"  # noqa: N815
    actionParameters: Annotated[list[ActionParameter], Field(max_length=100)] = []  # noqa: N815


class VdaBinding(_Model):
    """Which vehicle of a VDA 5050 network a robot is (its topics'
    ``manufacturer/serialNumber``)."""

    manufacturer: VdaName
    serialNumber: VdaName  # noqa: N815 (VDA 5050's name)


class Task(_Model):
    """A task and the features it requires, each with a weight in (0, 1], and what a
    robot does there (``action``; none said: VDA 5050's ``noop``)."""

    id: Name
    name: Name | None = None
    requires: Requirements
    action: Action | None = None

    @property
    def title(self) -> str:
        """The long name, or the id when the task has none."""
        return self.name or self.id


class Robot(_Model):
    """A robot and its capabilities, each with a weight in (0, 1], and, for a vehicle on a
    VDA 5050 network, which one it is (``vda``)."""

    name: Name
    capabilities: FeatureSet = Field(default_factory=dict)
    vda: VdaBinding | None = None


class ScenarioWarning(UserWarning):
    """A scenario that is valid but probably not what was meant."""


class Scenario(_Model):
    """Features, tasks and robots, cross-checked: every name is known and unique."""

    name: Name
    features: list[Feature] = Field(min_length=1)
    tasks: list[Task] = Field(min_length=1)
    robots: list[Robot] = Field(min_length=1)

    @model_validator(mode="after")
    def _cross_check(self) -> Scenario:
        _unique(self.features, "features", "name", "feature name")
        _unique(self.tasks, "tasks", "id", "task id")
        _check_features(self.tasks, "tasks", "requires", self.feature_names)
        _check_robots(self.robots, self.feature_names)
        return self

    @property
    def feature_names(self) -> list[str]:
        return [f.name for f in self.features]

    @property
    def task_ids(self) -> list[str]:
        return [t.id for t in self.tasks]

    @property
    def robot_names(self) -> list[str]:
        return [r.name for r in self.robots]

    def with_robots(self, robots: Iterable[Robot | dict[str, Any]]) -> Scenario:
        """The same features and tasks with another fleet (validated against them)."""
        fleet = validate_robots(robots, self.feature_names)
        return self.model_copy(update={"robots": fleet})

    def to_data(self) -> dict[str, Any]:
        """Plain data in the file format; all-ones weights are written as lists."""

        def features(weights: dict[str, float]) -> list[str] | dict[str, float]:
            return list(weights) if all(w == 1.0 for w in weights.values()) else dict(weights)

        return {
            "name": self.name,
            "features": [{"name": f.name, "group": f.group} for f in self.features],
            "tasks": [{"id": t.id, **({"name": t.name} if t.name else {}),
                       "requires": features(t.requires),
                       **({"action": t.action.model_dump()} if t.action else {})}
                      for t in self.tasks],
            "robots": [{"name": r.name, "capabilities": features(r.capabilities),
                        **({"vda": r.vda.model_dump()} if r.vda else {})}
                       for r in self.robots],
        }

    def to_yaml(self) -> str:
        text: str = yaml.dump(self.to_data(), Dumper=_DUMPER, sort_keys=False,
                              allow_unicode=True, width=100)
        return text

    def to_json(self) -> str:
        return json.dumps(self.to_data(), ensure_ascii=False, separators=(",", ":"))


def _unique(items: Sequence[BaseModel], kind: str, attr: str, what: str) -> None:
    seen: dict[str, int] = {}
    for i, item in enumerate(items):
        key = getattr(item, attr)
        if key in seen:
            raise ScenarioError(f"duplicate {what} '{key}' (first at {kind}[{seen[key]}])",
                                (kind, i, attr), code="duplicate_name")
        seen[key] = i


def _check_features(items: Sequence[BaseModel], kind: str, field: str, names: list[str]
                    ) -> None:
    known = set(names)
    for i, item in enumerate(items):
        for j, feature in enumerate(getattr(item, field)):
            if feature not in known:
                raise unknown("feature", feature, names, (kind, i, field, j), listing=False)


def _check_robots(robots: Sequence[Robot], names: list[str]) -> None:
    _unique(robots, "robots", "name", "robot name")
    _check_features(robots, "robots", "capabilities", names)


def validate_robots(robots: Iterable[Robot | dict[str, Any]], feature_names: list[str]
                    ) -> list[Robot]:
    """A fleet as a list of :class:`Robot`: each valid, names unique, every capability a
    known feature. Errors are located as ``robots[i]...``."""
    if isinstance(robots, str | bytes | dict) or not isinstance(robots, Iterable):
        raise ScenarioError(f"robots must be a list of robots, got {describe_value(robots)}",
                            ("robots",), code="wrong_type")
    fleet = [robot if isinstance(robot, Robot) else _robot(robot, ("robots", i))
             for i, robot in enumerate(robots)]
    if not fleet:
        raise ScenarioError("a fleet needs at least one robot", ("robots",), code="empty")
    try:
        _check_robots(fleet, feature_names)
    except InputError as exc:
        raise ScenarioError(exc.message, exc.loc, code=exc.code) from None
    return fleet


def _robot(data: object, loc: Loc) -> Robot:
    """A robot from plain data, checked by the same rules as :class:`Robot` (directly: a
    fleet may change every second, and this is a quarter of pydantic's cost)."""
    if not isinstance(data, dict):
        raise ScenarioError(f"a robot must be a mapping with name and capabilities, got "
                            f"{describe_value(data)}", loc, code="wrong_type")
    extra = [k for k in data if k not in ("name", "capabilities", "vda")]
    if extra:
        raise ScenarioError("unknown field", loc + (extra[0],), code="unknown_field")
    if "name" not in data:
        raise ScenarioError("missing required field", loc + ("name",), code="missing_field")
    try:
        name = clean_name(data["name"], "a name", loc + ("name",))
        capabilities = feature_weights(data.get("capabilities", {}), allow_empty=True,
                                       loc=loc + ("capabilities",))
    except InputError as exc:
        raise ScenarioError(exc.message, exc.loc, code=exc.code) from None
    vda = data.get("vda")
    if vda is not None and not isinstance(vda, VdaBinding):
        try:
            vda = VdaBinding.model_validate(vda)
        except ValidationError as exc:
            problem = first_problem(exc)
            raise ScenarioError(problem.message, loc + ("vda", *problem.loc),
                                code=problem.code) from None
    return Robot.model_construct(name=name, capabilities=capabilities, vda=vda)


_CODES = {"missing": "missing_field", "extra_forbidden": "unknown_field",
          "too_short": "empty", "literal_error": "invalid_choice"}


def first_problem(exc: ValidationError) -> ScenarioError:
    """The first pydantic error as a :class:`ScenarioError` with a clean location.

    An :class:`InputError` raised by one of socm's validators keeps its code and
    message; its location is appended to pydantic's.
    """
    err = exc.errors(include_url=False)[0]
    loc = tuple(err["loc"])
    original = (err.get("ctx") or {}).get("error")
    if isinstance(original, InputError):
        return ScenarioError(original.message, loc + original.loc, code=original.code)
    kind, msg = err["type"], err["msg"]
    code = _CODES.get(kind, "wrong_type" if kind.endswith("_type") else "invalid_input")
    if kind == "missing":
        msg = "missing required field"
    elif kind == "extra_forbidden":
        msg = "unknown field"
    elif kind == "value_error":
        msg = msg.removeprefix("Value error, ")
    elif "input" in err:
        msg = f"{msg[0].lower()}{msg[1:]} (got {describe_value(err['input'])})"
    if kind == "too_short" and loc and loc[-1] in ("tasks", "robots", "features"):
        msg = f"must list at least one {loc[-1][:-1]}"
    return ScenarioError(msg, loc, code=code)


def top_level_error(data: Any, expected: str, source: str, list_hint: str = "") -> ScenarioError:
    """The error for a document whose top level is not a mapping."""
    kinds = {list: f"a list{list_hint}", str: "a string", int: "a number", float: "a number",
             bool: "a boolean"}
    got = "an empty file" if data is None else kinds.get(type(data), f"a {type(data).__name__}")
    return ScenarioError(f"the top level must be a mapping with {expected}; got {got}",
                         source=source, code="wrong_type")


def validate_scenario(data: Any, source: str = "<data>") -> Scenario:
    """Validate plain data (as read from a file) into a :class:`Scenario`."""
    if not isinstance(data, dict):
        raise top_level_error(data, "name, features, tasks and robots", source)
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        raise first_problem(exc).located(source) from None
    except InputError as exc:
        raise ScenarioError(exc.message, exc.loc, source, code=exc.code) from None
    for i, robot in enumerate(scenario.robots):
        if not robot.capabilities:
            warnings.warn(f"{source}: {format_loc(('robots', i))}: robot '{robot.name}' has no "
                          "capabilities and can never fully do a task",
                          ScenarioWarning, stacklevel=2)
    return scenario


@functools.cache
def builtin(name: str) -> Scenario:
    """A built-in scenario, parsed once: scenarios are immutable, so all share it."""
    text = resources.files("socm.core.scenarios").joinpath(BUILTIN[name]).read_text("utf-8")
    return validate_scenario(yaml.safe_load(text), name)


#: ``read_file(path) -> Scenario``: reading a scenario file is :mod:`socm.io`'s part (core
#: never imports io), so io installs its reader here when it is imported.
read_file: Callable[[Path], Scenario] | None = None


def as_scenario(source: Scenario | str | Path) -> Scenario:
    """A :class:`Scenario`, a built-in scenario's name, or a path to a scenario file."""
    if isinstance(source, Scenario):
        return source
    if isinstance(source, str) and source in BUILTIN:
        return builtin(source)
    if not isinstance(source, str | Path):
        raise ScenarioError(f"a scenario is a Scenario, a built-in name ({', '.join(BUILTIN)}) "
                            f"or a path, got {describe_value(source)}", code="wrong_type")
    return _io_hooks.need(read_file)(Path(source))
