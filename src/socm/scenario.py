"""The scenario model: features, tasks and robots (the paper's Tables I and II).

A scenario file is YAML (``.yaml``/``.yml``) or JSON (``.json``)::

    name: my-fleet
    features:
      - {name: Camera, group: sensor}
    tasks:
      - {id: Look, name: Look around, requires: [Camera]}
    robots:
      - {name: Rover, capabilities: {Camera: 0.5}}

``requires`` and ``capabilities`` are a list of feature names (weight 1 each)
or a mapping feature name -> weight in (0, 1]. After validation both are
always mappings, in the order given.
"""

from __future__ import annotations

import functools
import json
import warnings
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    StringConstraints,
    Tag,
    ValidationError,
    field_validator,
    model_validator,
)

from .errors import ScenarioError, describe_value, format_loc, suggest

__all__ = ["Feature", "Robot", "Scenario", "ScenarioWarning", "Task", "load_scenario"]

BUILTIN = {"paper": "paper.yaml"}
# libyaml's safe loader and dumper where PyYAML was built with it: same results, faster.
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """The safe loader, refusing a key given twice in one mapping: YAML would keep
    the last silently, and a repeated ``tasks:`` would drop the first list."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            first = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":  # `<<: *anchor`, not a key
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    if key in first:
                        raise yaml.constructor.ConstructorError(
                            None, None, f"duplicate key '{key}' (first on line {first[key]})",
                            key_node.start_mark)
                except TypeError:  # an unhashable key: the base class says so
                    break
                first[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep)


def _unique_pairs(pairs: list) -> dict:
    """``json.loads`` hook: the same refusal of a repeated key for JSON."""
    out = {}
    for key, value in pairs:
        if key in out:
            raise ScenarioError(f"malformed JSON: duplicate key '{key}'")
        out[key] = value
    return out


Name = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1), Field(strict=True)]


def _queryable(name: str) -> str:
    if "," in name or "=" in name:
        raise ValueError(f"feature name '{name}' holds ',' or '=', which separate "
                         "--requires items and weights; rename it")
    return name


#: A feature's name: also written in ``--requires "A,B=0.5"``, so no ',' or '='.
FeatureName = Annotated[Name, AfterValidator(_queryable)]
Weight = Annotated[float, Field(gt=0, le=1, allow_inf_nan=False, strict=True)]


def _shape(value: Any) -> str | None:
    if isinstance(value, list):
        return "list"
    if isinstance(value, dict):
        return "mapping"
    return None


# A list of names or a mapping name -> weight; anything else is one clear error.
FeatureSet = Annotated[
    Annotated[list[Name], Tag("list")] | Annotated[dict[Name, Weight], Tag("mapping")],
    Discriminator(
        _shape,
        custom_error_type="feature_set",
        custom_error_message="must be a list of feature names or a mapping feature -> weight",
    ),
]
_UNION_TAGS = ("list", "mapping")


def as_weights(value: list[str] | dict[str, float]) -> dict[str, float]:
    """A feature set as a mapping name -> weight (a list: weight 1 each, no repeats)."""
    if isinstance(value, dict):
        return dict(value)
    seen: dict[str, int] = {}
    for i, name in enumerate(value):
        if name in seen:
            raise ValueError(f"feature '{name}' is listed twice (items {seen[name]} and {i})")
        seen[name] = i
    return dict.fromkeys(value, 1.0)


def _required(value: list[str] | dict[str, float]) -> dict[str, float]:
    weights = as_weights(value)
    if not weights:
        raise ValueError("must name at least one feature")
    return weights


#: What a task requires: a non-empty feature set, as a mapping name -> weight.
Requirements = Annotated[FeatureSet, AfterValidator(_required)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Feature(_Model):
    """A hardware feature: a sensor, an actuator or a descriptor."""

    name: FeatureName
    group: Literal["sensor", "actuator", "descriptor"]


class Task(_Model):
    """A task and the features it requires, each with a weight in (0, 1]."""

    id: Name
    name: Name | None = None
    requires: Requirements

    @property
    def title(self) -> str:
        """The long name, or the id when the task has none."""
        return self.name or self.id


class Robot(_Model):
    """A robot and its capabilities, each with a weight in (0, 1]."""

    name: Name
    capabilities: FeatureSet = Field(default_factory=dict)

    @field_validator("capabilities", mode="after")
    @classmethod
    def _weights(cls, value):
        return as_weights(value)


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
        _unique(self.robots, "robots", "name", "robot name")
        names = self.feature_names
        known = set(names)
        for kind, items, field in (("tasks", self.tasks, "requires"),
                                   ("robots", self.robots, "capabilities")):
            for i, item in enumerate(items):
                for j, feature in enumerate(getattr(item, field)):
                    if feature not in known:
                        raise ScenarioError(
                            f"unknown feature '{feature}'{suggest(feature, names)}",
                            (kind, i, field, j),
                        )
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

    def to_data(self) -> dict:
        """Plain data in the file format; all-ones weights are written as lists."""

        def features(weights: dict[str, float]):
            return list(weights) if all(w == 1.0 for w in weights.values()) else dict(weights)

        return {
            "name": self.name,
            "features": [{"name": f.name, "group": f.group} for f in self.features],
            "tasks": [{"id": t.id, **({"name": t.name} if t.name else {}),
                       "requires": features(t.requires)} for t in self.tasks],
            "robots": [{"name": r.name, "capabilities": features(r.capabilities)}
                       for r in self.robots],
        }

    def to_yaml(self) -> str:
        return yaml.dump(self.to_data(), Dumper=_DUMPER, sort_keys=False, allow_unicode=True,
                         width=100)

    def to_json(self) -> str:
        return json.dumps(self.to_data(), ensure_ascii=False, separators=(",", ":"))


def _unique(items, kind: str, attr: str, what: str) -> None:
    seen: dict[str, int] = {}
    for i, item in enumerate(items):
        key = getattr(item, attr)
        if key in seen:
            raise ScenarioError(f"duplicate {what} '{key}' (first at {kind}[{seen[key]}])",
                                (kind, i, attr))
        seen[key] = i


def read_data(path: Path, builtins: bool = True) -> Any:
    """Parse a YAML or JSON file, chosen by extension.

    Problems raise :class:`ScenarioError` without a source (see
    :meth:`ScenarioError.located`). ``builtins``: mention the built-in scenarios
    in the messages (for scenario files; off for other files).
    """
    suffix = path.suffix.lower()
    if path.is_dir():
        raise ScenarioError("is a directory, not a file")
    if path.exists() and not path.is_file():
        raise ScenarioError("not a regular file")
    if suffix not in (".yaml", ".yml", ".json"):
        names = ", ".join(sorted(BUILTIN))
        also = (f", or a built-in scenario: {names}{suggest(path.name.lower(), BUILTIN)}"
                if builtins else "")
        raise ScenarioError(f"unsupported file type '{suffix or path.name}': use .yaml, .yml "
                            f"or .json{also}")
    try:
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark is not content
    except FileNotFoundError:
        hint = suggest(path.name, BUILTIN) if builtins else ""
        raise ScenarioError(f"no such file{hint}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"cannot read file ({exc.__class__.__name__}: {exc})") from None
    try:
        if suffix == ".json":
            return json.loads(text, object_pairs_hook=_unique_pairs)
        return yaml.load(text, Loader=_Loader)
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"line {exc.lineno}, column {exc.colno}: malformed JSON: "
                            f"{exc.msg}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ScenarioError(f"{where}malformed YAML: {problem}") from None


def first_problem(exc: ValidationError) -> ScenarioError:
    """The first pydantic error as a :class:`ScenarioError` with a clean location."""
    err = exc.errors(include_url=False)[0]
    original = (err.get("ctx") or {}).get("error")
    if isinstance(original, ScenarioError):
        return original
    loc = list(err["loc"])
    # Drop the union tag pydantic puts after `requires`/`capabilities`.
    for i in range(len(loc) - 1):
        if loc[i] in ("requires", "capabilities") and loc[i + 1] in _UNION_TAGS:
            del loc[i + 1]
            break
    kind, msg = err["type"], err["msg"]
    if kind == "missing":
        msg = "missing required field"
    elif kind == "extra_forbidden":
        msg = "unknown field"
    elif kind == "value_error":
        msg = msg.removeprefix("Value error, ")
    elif kind != "feature_set" and "input" in err:
        msg = f"{msg[0].lower()}{msg[1:]} (got {describe_value(err['input'])})"
    if kind == "too_short" and loc and loc[-1] in ("tasks", "robots", "features"):
        msg = f"must list at least one {loc[-1][:-1]}"
    return ScenarioError(msg, tuple(loc))


def validate_scenario(data: Any, source: str = "<data>") -> Scenario:
    """Validate plain data (as read from a file) into a :class:`Scenario`."""
    if not isinstance(data, dict):
        kinds = {list: "a list", str: "a string", int: "a number", float: "a number",
                 bool: "a boolean"}
        got = "an empty file" if data is None else kinds.get(type(data),
                                                             f"a {type(data).__name__}")
        raise ScenarioError(f"the top level must be a mapping with name, features, tasks and "
                            f"robots; got {got}", source=source)
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        raise first_problem(exc).located(source) from None
    except ScenarioError as exc:
        raise exc.located(source) from None
    for i, robot in enumerate(scenario.robots):
        if not robot.capabilities:
            warnings.warn(f"{source}: {format_loc(('robots', i))}: robot '{robot.name}' has no "
                          "capabilities and can never fully do a task",
                          ScenarioWarning, stacklevel=2)
    return scenario


@functools.cache
def _builtin(name: str) -> Scenario:
    """A built-in scenario, parsed once: scenarios are immutable, so all share it."""
    text = resources.files("socm.scenarios").joinpath(BUILTIN[name]).read_text("utf-8")
    return validate_scenario(yaml.safe_load(text), name)


def load_scenario(source: str | Path | Scenario) -> Scenario:
    """Load and validate a scenario.

    Parameters
    ----------
    source : str, Path or Scenario
        A path to a ``.yaml``, ``.yml`` or ``.json`` file, or the name of a
        built-in scenario (``"paper"``: Tables I and II of the paper).

    Raises
    ------
    ScenarioError
        One message naming the file, the field (``tasks[3].requires[1]``) and
        the problem, with a suggestion for a misspelled feature.
    """
    if isinstance(source, Scenario):
        return source
    if isinstance(source, str) and source in BUILTIN:
        return _builtin(source)
    path = Path(source)
    try:
        data = read_data(path)
    except ScenarioError as exc:
        raise exc.located(str(path)) from None
    return validate_scenario(data, str(path))

